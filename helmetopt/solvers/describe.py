"""What produced a number: the ``"solver"`` record of every JSON output that reports
simulated metrics (``{"name": ..., "step_s": ...}``; ``step_s`` is null for an
adaptive solver, which gives its tolerances instead)."""


def solver_record(solver) -> dict:
    """``{"name", "step_s", ...}`` of a matrix or drop solver.

    Fixed-step solvers (:class:`~helmetopt.solvers.ExponentialDIRKSolver`) give their
    step [s], step count and simulated horizon [s]; adaptive ones (the Tsit5 reference
    :class:`~helmetopt.solvers.Tsit5Solver`, the drop scenario's
    :class:`~helmetopt.scenarios.drop.DropImpact`) give ``step_s`` null and their
    relative and absolute tolerances.
    """
    name = type(solver).__name__
    if hasattr(solver, "step_s"):
        return {
            "name": name,
            "step_s": float(solver.step_s),
            "num_steps": int(solver.num_steps),
            "horizon_s": float(f"{solver.step_s * solver.num_steps:.12g}"),
        }
    return {"name": f"{name} (Tsit5, adaptive)", "step_s": None, "rtol": float(solver.rtol), "atol": float(solver.atol)}
