"""Accuracy of the fixed-step batch solver against a tight adaptive reference.

Run: ``python benchmarks/bench_accuracy.py`` (writes benchmarks/out/bench_accuracy.json).

Reference: Diffrax Tsit5 with a PID controller at rtol 1e-10, atol 1e-13. For the five
helmets over the 24 tests, the worst relative error of each peak metric of
``BATCH_SOLVER`` (50 us steps, 10 kHz output: optimisation and sweeps) and
``REPORTING_SOLVER`` (12.5 us steps, 10 kHz output: ``helmetopt evaluate``):

- ``same_grid``: the reference is output at the fixed-step solver's own sample times, so
  both feed identical metric code on identical grids and the difference is the
  integration error alone;
- ``dense_reference``: the reference is output every 2.5 us, so the difference adds
  the effect of computing the metrics from 10 kHz samples (a peak between samples,
  HIC windows and DAMAGE's hold on a coarser grid).
"""

import equinox as eqx
import numpy as np
from _common import write

import helmetopt  # noqa: F401
from helmetopt.scenarios.helmets import HELMETS, helmet_pads
from helmetopt.scenarios.matrix import BATCH_SOLVER, REPORTING_SOLVER, evaluate_matrix, load_test_matrix
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES
from helmetopt.solvers import Tsit5Solver

METRICS = tuple(HISTOGRAM_RANGES)
TIGHT = {"rtol": 1e-10, "atol": 1e-13, "max_steps": 400_000}
DENSE_REFERENCE = Tsit5Solver(num_samples=12001, **TIGHT)
SOLVERS = {"batch_solver": BATCH_SOLVER, "reporting_solver": REPORTING_SOLVER}


def same_grid_reference(solver) -> Tsit5Solver:
    """The tight reference output at ``solver``'s sample times."""
    times = solver.sample_times_s()
    return Tsit5Solver(duration_s=float(times[-1]), first_sample_s=float(times[0]), num_samples=times.size, **TIGHT)


def worst_errors(metrics, reference) -> dict:
    return {
        name: float(np.max(np.abs(np.asarray(getattr(metrics, name)) / np.asarray(getattr(reference, name)) - 1)))
        for name in METRICS
    }


def main() -> None:
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(evaluate_matrix)
    errors = {f"{label}_{kind}": {} for label in SOLVERS for kind in ("same_grid", "dense_reference")}
    for helmet in HELMETS:
        pads = helmet_pads(helmet, matrix)
        dense = evaluate(matrix, pads, DENSE_REFERENCE)
        assert bool(np.all(dense.solver_succeeded)), helmet
        for label, solver in SOLVERS.items():
            metrics = evaluate(matrix, pads, solver)
            reference = evaluate(matrix, pads, same_grid_reference(solver))
            assert bool(np.all(reference.solver_succeeded)), helmet
            errors[f"{label}_same_grid"][helmet] = worst_errors(metrics, reference)
            errors[f"{label}_dense_reference"][helmet] = worst_errors(metrics, dense)
        print(helmet, {key: max(value[helmet].values()) for key, value in errors.items()}, flush=True)
    worst = {label: {name: max(errors[label][h][name] for h in HELMETS) for name in METRICS} for label in errors}
    path = write("bench_accuracy", {"max_relative_error": errors, "worst_over_helmets": worst})
    columns = list(errors)
    print(f"{'worst relative error, 24 tests x 5 helmets':44}" + "".join(f"{c:>32}" for c in columns))
    for name in METRICS:
        print(f"{name:44}" + "".join(f"{worst[c][name]:32.2e}" for c in columns))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
