"""``helmetopt ocp``: the force that minimises brain-skull motion in THIM (paper Fig. 6)."""

import argparse
import time

from . import _progress
from ._common import EXIT_SOLVER_FAILURE, LazyChoices, emit, fail, plot_folder, positive_float, stdout_to_stderr
from ._drops import head_parameters

_OCP = "helmetopt.optimize.ocp_variants"

PLOT_FILE = "ocp_force.png"
MAX_NODES = 2000
"""Most force intervals ``--nodes`` takes: the solver's matrices grow as the square of
the nodes, and past a few thousand they outgrow a workstation's memory."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"nodes must be a whole number of force intervals, got {text!r}") from None
    if not 0 < value <= MAX_NODES:
        raise argparse.ArgumentTypeError(
            f"nodes must be in 1..{MAX_NODES}, got {value} (memory grows as the square of the nodes)"
        )
    return value


def register(commands) -> None:
    parser = commands.add_parser("ocp", help="optimal impact force on THIM (paper claim 1)")
    parser.add_argument(
        "--direction",
        choices=LazyChoices("helmetopt.optimize.ocp", "DIRECTIONS", sort=True),
        metavar="DIRECTION",
        required=True,
        help="%(choices)s; ap: front 0.45 kg skull, lr: side 0.25 kg",
    )
    parser.add_argument(
        "--speed", type=positive_float("speed", "m/s", "speed_m_s"), required=True, help="impact speed v0 [m/s]"
    )
    parser.add_argument(
        "--stroke", type=positive_float("stroke", "m", "stroke_m"), required=True, help="pad stroke D [m]"
    )
    parser.add_argument("--nodes", type=_positive_int, default=40, help="force intervals N (default 40)")
    for name, default, meaning in (
        ("formulation", "wellposed", ": paper (ill-posed) or wellposed"),
        ("objective", "elastic", "; delta: max |x_b-x_s|, elastic: max |x_1-x_s|"),
    ):
        # The registry that run() parses the name with gives the choices.
        parser.add_argument(
            f"--{name}",
            choices=LazyChoices(_OCP, f"{name.upper()}S"),
            metavar=name.upper(),
            default=default,
            help=f"%(choices)s{meaning} [{default}]",
        )
    parser.add_argument(
        "--solver", choices=("jax", "casadi"), default="jax", help="JAX augmented Lagrangian or CasADi/IPOPT"
    )
    parser.add_argument(
        "--plot", metavar="DIR", help=f"write {PLOT_FILE} (the force profile against the constant force) here"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def run(args) -> int:
    import jax
    import numpy as np

    from ..optimize.ocp import DIRECTIONS, ForceOCP, ImpactCase
    from ..optimize.ocp_variants import FORMULATIONS, OBJECTIVES

    folder = plot_folder(args.plot, (PLOT_FILE,))
    formulation, objective = FORMULATIONS[args.formulation](), OBJECTIVES[args.objective]()
    problem = ForceOCP(formulation=formulation, objective=objective, num_intervals=args.nodes)
    case = ImpactCase(DIRECTIONS[args.direction](), args.speed, args.stroke)
    start = time.perf_counter()
    if args.solver == "casadi":
        from ..optimize.casadi_ref import _casadi, solve_casadi

        _casadi()  # a missing CasADi is one line of error, before any progress line
        # IPOPT writes to file descriptor 1 from C; stdout carries only the result.
        with _progress.phase(f"ocp: solving with IPOPT, {args.nodes} intervals"), stdout_to_stderr():
            solution = solve_casadi(problem, case)
    else:
        with _progress.phase(f"ocp: solving, {args.nodes} intervals", compiles=f"ocp-{args.nodes}"):
            solution = jax.block_until_ready(problem.solve_batch(jax.tree.map(lambda leaf: leaf[None], case)))
            solution = jax.tree.map(lambda leaf: leaf[0], solution)
    payload = {
        "direction": args.direction,
        "speed_m_s": args.speed,
        "stroke_m": args.stroke,
        "formulation": formulation.name,
        "objective": objective.name,
        "solver": args.solver,
        "objective_m": solution.objective_m,
        "max_relative_displacement_m": solution.max_relative_displacement_m,
        "max_spring_deflection_m": solution.max_spring_deflection_m,
        "creep_bound_m": solution.creep_bound_m,
        "t_f_s": solution.final_time_s,
        "force_N": solution.force_N,
        "time_s": solution.time_s,
        "energy_fraction": {
            "force": solution.energy.force,
            "brain_dampers": solution.energy.brain_dampers,
            "residual": solution.energy.residual,
        },
        "constant_force_N": case.constant_force_N,
        "constant_force_objective_m": solution.constant_force_objective_m,
        "solve_time_s": time.perf_counter() - start,
        "converged": solution.converged,
        "max_violation": solution.max_violation,
        "degenerate": solution.degenerate,
        "degeneracy": {
            "final_time_collapsed": solution.final_time_collapsed,
            "force_spike": solution.force_spike,
            "brain_momentum_fraction_at_t_f": solution.brain_momentum_fraction,
        },
        "head": {**head_parameters(case.head), "model": f"thim-{args.direction}"},
        "plot_file": None,
    }
    values = (solution.objective_m, solution.max_relative_displacement_m, solution.final_time_s, solution.force_N)
    if not all(np.all(np.isfinite(np.asarray(v))) for v in values):
        fail(
            f"the OCP solver produced non-finite values at {args.speed:g} m/s and stroke {args.stroke:g} m "
            "(overflow or divergence); no result was produced",
            EXIT_SOLVER_FAILURE,
        )
    if folder is not None:
        payload["plot_file"] = str(_plot(folder / PLOT_FILE, solution, case, args))
    emit(payload, args.json, _render)
    return 0


def _plot(path, solution, case, args):
    """Draw the solution's force profile at ``path`` (its folder created); returns it."""
    import numpy as np

    from ..io.plots import plot_ocp_force

    path.parent.mkdir(parents=True, exist_ok=True)
    plot_ocp_force(
        path,
        np.asarray(solution.time_s),
        np.asarray(solution.force_N),
        float(case.constant_force_N),
        float(case.stopping_time_s),
        f"THIM {args.direction.upper()} at {args.speed:g} m/s, stroke {1e3 * args.stroke:g} mm: "
        f"{args.formulation} formulation, {args.objective} objective ({args.solver})",
    )
    return path


def _render(p: dict) -> str:
    lines = [
        f"ocp: THIM {p['direction']} at {p['speed_m_s']} m/s, stroke {p['stroke_m']} m, "
        f"{p['formulation']} formulation, {p['objective']} objective, {p['solver']} solver",
        f"  objective             {p['objective_m'] * 1e3:.4f} mm  "
        f"(constant force: {p['constant_force_objective_m'] * 1e3:.4f} mm)",
        f"  max brain-skull disp. {p['max_relative_displacement_m'] * 1e3:.4f} "
        f"mm  (creep bound {p['creep_bound_m'] * 1e3:.4f} mm)",
        f"  max spring deflection {p['max_spring_deflection_m'] * 1e3:.4f} mm",
        f"  t_f                   {p['t_f_s'] * 1e3:.3f} ms, peak force "
        f"{max(p['force_N']):.1f} N (constant {p['constant_force_N']:.1f} N)",
        f"  energy                force {100 * p['energy_fraction']['force']:.2f} %, brain dampers "
        f"{100 * p['energy_fraction']['brain_dampers']:.2f} %, residual {100 * p['energy_fraction']['residual']:.2f} %",
        f"  solved in {p['solve_time_s']:.1f} s, converged: {p['converged']}",
    ]
    if p["degenerate"]:
        d = p["degeneracy"]
        lines.append(
            f"  DEGENERATE: t_f collapsed {d['final_time_collapsed']}, force spike {d['force_spike']}, "
            f"brain momentum left at t_f {100 * d['brain_momentum_fraction_at_t_f']:.0f} %"
        )
    return "\n".join(lines)
