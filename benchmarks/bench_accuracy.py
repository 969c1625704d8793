"""Accuracy of the split-step batch solver against a tight adaptive reference.

Run: ``python benchmarks/bench_accuracy.py`` (writes benchmarks/out/bench_accuracy.json).

Reference: Diffrax Tsit5 with a PID controller at rtol 1e-10, atol 1e-13, output every
2.5 us. Compared, for the five helmets over the 24 tests, the relative error of each
peak metric of (a) the split solver with output at every 25 us step (its integration
error), (b) ``BATCH_SOLVER`` (25 us steps, 10 kHz output: what optimisation and sweeps
use) and (c) ``REPORTING_SOLVER`` (6.25 us steps, 10 kHz output: ``helmetopt evaluate``).
"""

import equinox as eqx
import numpy as np

import helmetopt  # noqa: F401
from _common import write
from helmetopt.scenarios.helmets import HELMETS, helmet_pads
from helmetopt.scenarios.impactor_solve import ImpactorSolver
from helmetopt.scenarios.matrix import BATCH_SOLVER, REPORTING_SOLVER, evaluate_matrix, load_test_matrix
from helmetopt.scenarios.sweep import HISTOGRAM_RANGES
from helmetopt.solvers import SplitStepSolver

METRICS = tuple(HISTOGRAM_RANGES)
REFERENCE = ImpactorSolver(num_samples=12001, rtol=1e-10, atol=1e-13, max_steps=400_000)
EVERY_STEP = SplitStepSolver(step_s=BATCH_SOLVER.step_s, num_steps=BATCH_SOLVER.num_steps, save_every=1)


def main() -> None:
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(evaluate_matrix)
    errors = {"every_step": {}, "batch_solver": {}, "reporting_solver": {}}
    for helmet in HELMETS:
        pads = helmet_pads(helmet, matrix)
        reference = evaluate(matrix, pads, REFERENCE)
        assert bool(np.all(reference.solver_succeeded)), helmet
        for label, solver in [("every_step", EVERY_STEP), ("batch_solver", BATCH_SOLVER), ("reporting_solver", REPORTING_SOLVER)]:
            metrics = evaluate(matrix, pads, solver)
            errors[label][helmet] = {
                name: float(np.max(np.abs(np.asarray(getattr(metrics, name)) / np.asarray(getattr(reference, name)) - 1)))
                for name in METRICS
            }
        print(helmet, errors["batch_solver"][helmet], flush=True)
    worst = {
        label: {name: max(errors[label][h][name] for h in HELMETS) for name in METRICS} for label in errors
    }
    path = write("bench_accuracy", {"max_relative_error": errors, "worst_over_helmets": worst})
    print(f"{'max relative error over 24 tests x 5 helmets':46}{'25us/40kHz':>12}{'25us/10kHz':>12}{'6.25us/10kHz':>14}")
    for name in METRICS:
        row = "".join(f"{worst[label][name]:12.2e}" for label in ["every_step", "batch_solver"])
        print(f"{name:46}{row}{worst['reporting_solver'][name]:14.2e}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
