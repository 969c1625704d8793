"""Cost of the brain-strain estimate (MPS95, CSDM15) in the matrix evaluation and in the
optimiser's step.

Run: ``python benchmarks/bench_strain.py`` (writes benchmarks/out/bench_strain.json).

1. Forward: the 24-test matrix with the liquid helmet under the batch solver, compiled
   three times: returning every metric (the optimiser's metrics: exact and smooth
   strain), every metric but the smooth strain (what a report reads: MPS95, CSDM15 and
   their validity), and every metric but the strain network's (XLA drops the network
   and its features when nothing reads them). The ratios are what MPS95 adds to the
   matrix's evaluation (issue target: <= 1.20).
2. Step: the optimisation step's program (:func:`helmetopt.optimize.loop._merit_fields`,
   value and gradient of the augmented Lagrangian with the metrics as auxiliaries) on the
   default design, with the objective ``{damage = 1}`` and ``{damage = 1, mps95 = 1}``
   (issue target: <= 1.30), with the default constraints (drop certification). Both
   report the exact MPS95 among their metrics; the second differentiates the smooth one.

Calls are timed warm and interleaved over rounds (best of each round, best round).
"""

import equinox as eqx
import jax
import numpy as np
from _common import best_time_s, machine, write

import helmetopt  # noqa: F401
from helmetopt.optimize import loop
from helmetopt.optimize.objectives import DesignObjective
from helmetopt.optimize.problem import build_problem
from helmetopt.optimize.settings import ObjectiveSettings, RobustSettings, StudySettings
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import BATCH_SOLVER, MatrixMetrics, evaluate_matrix, load_test_matrix

ROUNDS = 3
STRAIN_FIELDS = ("mps95", "csdm15", "smooth_mps95", "smooth_csdm15", "strain_max_abs_feature_z")
STRAIN_FIELDS += ("strain_out_of_distribution",)
SMOOTH_STRAIN_FIELDS = ("smooth_mps95", "smooth_csdm15")


def forward_calls():
    matrix = load_test_matrix()
    pads = helmet_pads("liquid", matrix)
    every = tuple(MatrixMetrics.__dataclass_fields__)
    without = tuple(name for name in every if name not in STRAIN_FIELDS)

    def call_for(names):
        return eqx.filter_jit(
            lambda p: {name: getattr(evaluate_matrix(matrix, p, BATCH_SOLVER), name) for name in names}
        )

    reported = tuple(name for name in every if name not in SMOOTH_STRAIN_FIELDS)
    return {
        "with_strain": (call_for(every), pads),
        "with_exact_strain": (call_for(reported), pads),
        "without_strain": (call_for(without), pads),
    }


def step_calls():
    objective, robust = ObjectiveSettings(terms={"damage": 1.0}), RobustSettings(validation_samples=0)
    config = StudySettings(objective=objective, robust=robust)
    problem = build_problem(config)
    trainable, frozen = eqx.partition(problem.design, problem.spec)
    batch, design = problem.training_batch, problem.design
    count = problem.constraints.count(batch.num_tests, design.num_regions, design.num_locations)
    multipliers, penalty = loop.merit_inputs(np.zeros(count), 1.0)
    metrics = loop.design_metrics(design, problem.spec, problem.objective, problem.constraints, batch)
    with_mps95 = DesignObjective({"damage": 1.0, "mps95": 1.0}, problem.objective.test_weights)
    with_mps95 = with_mps95.calibrated(metrics, design, batch)
    calls = {}
    for name, objective in (("damage", problem.objective), ("damage_and_mps95", with_mps95)):
        arguments = (frozen, objective, problem.constraints, multipliers, penalty, batch)
        calls[name] = (eqx.filter_jit(lambda t, a=arguments: loop._merit_fields(t, *a)), trainable)
    return calls


def interleaved(calls: dict) -> dict:
    for call, argument in calls.values():
        jax.block_until_ready(call(argument))
    rounds = {name: [] for name in calls}
    for _ in range(ROUNDS):
        for name, (call, argument) in calls.items():
            rounds[name].append(best_time_s(call, argument, repeats=5))
    return rounds


def main():
    host = machine()
    forward = interleaved(forward_calls())
    step = interleaved(step_calls())
    best_forward = {name: min(times) for name, times in forward.items()}
    best_step = {name: min(times) for name, times in step.items()}
    payload = {
        "machine": host,
        "forward": {
            "call": "24-test matrix, liquid helmet, BATCH_SOLVER (30 ms at 50 us steps)",
            "warm_call_s_per_round": forward,
            "best_warm_call_s": best_forward,
            "ratio_with_to_without_strain": best_forward["with_strain"] / best_forward["without_strain"],
            "ratio_with_exact_to_without_strain": best_forward["with_exact_strain"] / best_forward["without_strain"],
            "target_ratio": 1.20,
        },
        "step": {
            "call": "optimisation step (merit value and gradient, metrics as auxiliaries), default design",
            "warm_call_s_per_round": step,
            "best_warm_call_s": best_step,
            "ratio_with_to_without_mps95_term": best_step["damage_and_mps95"] / best_step["damage"],
            "target_ratio": 1.30,
        },
    }
    path = write("bench_strain", payload)
    print(path)
    print(f"forward with the exact strain only: {best_forward['with_exact_strain'] * 1e3:.1f} ms")
    print(
        f"forward: {best_forward['without_strain'] * 1e3:.1f} ms without strain, "
        f"{best_forward['with_strain'] * 1e3:.1f} ms with: "
        f"ratio {payload['forward']['ratio_with_to_without_strain']:.3f}"
    )
    print(
        f"step: {best_step['damage'] * 1e3:.1f} ms with {{damage}}, {best_step['damage_and_mps95'] * 1e3:.1f} ms with "
        f"{{damage, mps95}}: ratio {payload['step']['ratio_with_to_without_mps95_term']:.3f}"
    )


if __name__ == "__main__":
    main()
