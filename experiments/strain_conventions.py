"""How the KTH-trained strain network's MPS95 moves under the record conventions.

helmetopt feeds :class:`~helmetopt.metrics.strain.KTHStrainNetwork` the planar model's
head rotation in SAE J211 head axes (x forward, y right, z down) on the solver's own
samples: 30 ms from first contact at 10 kHz, head at rest (the REPORTING_SOLVER's
record, :func:`~helmetopt.scenarios.matrix.head_rotation_j211`). The network was
trained on KTH impacts whose records are short (the training mean of the integral of
|omega| is ~0.95 rad for a mean peak |omega| of 26 rad/s), while the authors' worked
examples are 300 ms at 10 kHz. This script recomputes MPS95 of the five helmets over
the 24 NFL tests under other choices, so that a reader sees how much each matters:

* axis signs: x, y or z negated alone, and the frame x forward / y left / z up;
* windows: the 30 ms record followed by its final angular velocity held (alpha = 0)
  to 100 ms and to 300 ms; a simulated 100 ms horizon (the same 12.5 us step);
  the simulated 100 ms then held to 300 ms; a 20 ms zero prefix before first contact;
* rate: the same 30 ms at 20 kHz (the same 12.5 us solver, every 4th step saved);
* solver: the BATCH_SOLVER's record (50 us steps), the one optimisation sees.

One simulation per helmet (12.5 us steps over 100 ms, every 4th step saved: 20 kHz)
gives the default record exactly (every 2nd sample of the first 30 ms are the
REPORTING_SOLVER's sample times (8k + 1) x 12.5 us); the script checks the default
row against :func:`~helmetopt.scenarios.matrix.evaluate_matrix` with REPORTING_SOLVER.
Reduction = 1 - liquid / mean of the four conventional helmets, per location at
9.3 m/s, mean (and sd) over locations. Nothing is tuned to the paper's numbers.

Writes experiments/out/strain_conventions.json and strain_conventions.md.
Run: python experiments/strain_conventions.py   (a few minutes on two cores)
"""

import json
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.metrics.strain import OUT_OF_DISTRIBUTION_Z, KTHStrainNetwork
from helmetopt.scenarios import CONVENTIONAL_HELMETS, HELMETS, evaluate_matrix, helmet_pads, load_test_matrix
from helmetopt.scenarios.impactor_solve import simulate_impact
from helmetopt.scenarios.matrix import BATCH_SOLVER, REPORTING_SOLVER, head_rotation_j211, impactor_for_test
from helmetopt.solvers import ExponentialDIRKSolver

OUT = Path(__file__).parent / "out"
SHELL = ("C", "D", "F", "R")
RATE_HZ = 10_000.0
WINDOW_S = 0.030
LONG_SOLVER = ExponentialDIRKSolver(
    step_s=REPORTING_SOLVER.step_s,
    num_steps=8000,
    save_every=REPORTING_SOLVER.save_every // 2,
    newton_iterations=REPORTING_SOLVER.newton_iterations,
    first_stage_newton_iterations=REPORTING_SOLVER.first_stage_newton_iterations,
)
"""REPORTING_SOLVER's scheme and step over 100 ms, saved at 20 kHz."""


def _log(message: str) -> None:
    print(f"[strain_conventions] {message}", file=sys.stderr, flush=True)


@eqx.filter_jit
def rotation_records(matrix, pads, solver):
    """Per test, the J211 angular velocity and acceleration on ``solver``'s samples."""
    pad_arrays, pad_static = eqx.partition(pads, eqx.is_array)

    def one(index, pad_leaves):
        impactor = impactor_for_test(matrix, index, eqx.combine(pad_leaves, pad_static))
        trajectory = simulate_impact(impactor, matrix.speed_m_s[index], solver)
        rotation = head_rotation_j211(trajectory, matrix.rotation_axis[index])
        return rotation.angular_velocity_rad_s, rotation.angular_accel_rad_s2

    return jax.vmap(one)(jnp.arange(matrix.num_tests), pad_arrays)


@eqx.filter_jit
def estimate(network, time_s, omega, alpha):
    """MPS95, CSDM15 and the worst feature |z| of a batch of records on one time grid."""
    result = jax.vmap(lambda w, a: network(time_s, w, a))(omega, alpha)
    return result.mps95, result.csdm15, result.max_abs_feature_z


def held(time_s, omega, alpha, until_s):
    """The record followed by its final angular velocity, alpha = 0, to ``until_s``."""
    step = time_s[1] - time_s[0]
    extra = int(round((until_s - (time_s[-1] - time_s[0] + step)) / step))
    tail_time = time_s[-1] + step * np.arange(1, extra + 1)
    tail_omega = np.repeat(omega[:, -1:, :], extra, axis=1)
    return (
        np.concatenate([time_s, tail_time]),
        np.concatenate([omega, tail_omega], axis=1),
        np.concatenate([alpha, np.zeros_like(tail_omega)], axis=1),
    )


def prefixed(time_s, omega, alpha, prefix_s):
    """A head at rest for ``prefix_s`` before the record."""
    step = time_s[1] - time_s[0]
    count = int(round(prefix_s / step))
    zeros = np.zeros((omega.shape[0], count, 3))
    return (
        np.concatenate([time_s[0] - step * np.arange(count, 0, -1), time_s]),
        np.concatenate([zeros, omega], axis=1),
        np.concatenate([zeros, alpha], axis=1),
    )


def signs(record, flip):
    time_s, omega, alpha = record
    s = np.asarray(flip, dtype=float)
    return time_s, omega * s, alpha * s


ROWS = (
    ("default", "J211 axes, 30 ms from first contact at 10 kHz (REPORTING_SOLVER)"),
    ("-x", "x negated (x rearward, y right, z down)"),
    ("-y", "y negated (x forward, y left, z down)"),
    ("-z", "z negated (x forward, y right, z up)"),
    ("-y-z", "x forward, y left, z up (the matrix's own head frame)"),
    ("hold_100ms", "30 ms, then the final omega held (alpha = 0) to 100 ms"),
    ("hold_300ms", "30 ms, then the final omega held (alpha = 0) to 300 ms"),
    ("simulated_100ms", "100 ms simulated (same 12.5 us step), 10 kHz"),
    ("simulated_100ms_hold_300ms", "100 ms simulated, then the final omega held to 300 ms"),
    ("prefix_20ms", "20 ms at rest before first contact, then the 30 ms"),
    ("rate_20kHz", "the 30 ms at 20 kHz (same solver, every 4th step saved)"),
    ("batch_solver", "the 30 ms at 10 kHz from BATCH_SOLVER (50 us steps; what optimisation sees)"),
)


def records(long, batch):
    """Every row's (time, omega, alpha) from the 100 ms 20 kHz run and the batch run."""
    long_time = np.asarray(LONG_SOLVER.sample_times_s())
    omega20, alpha20 = long
    window10 = int(round(WINDOW_S * RATE_HZ))
    time10, omega10, alpha10 = long_time[::2], omega20[:, ::2], alpha20[:, ::2]
    default = (time10[:window10], omega10[:, :window10], alpha10[:, :window10])
    simulated = (time10, omega10, alpha10)
    return {
        "default": default,
        "-x": signs(default, (-1, 1, 1)),
        "-y": signs(default, (1, -1, 1)),
        "-z": signs(default, (1, 1, -1)),
        "-y-z": signs(default, (1, -1, -1)),
        "hold_100ms": held(*default, 0.100),
        "hold_300ms": held(*default, 0.300),
        "simulated_100ms": simulated,
        "simulated_100ms_hold_300ms": held(*simulated, 0.300),
        "prefix_20ms": prefixed(*default, 0.020),
        "rate_20kHz": (long_time[: 2 * window10], omega20[:, : 2 * window10], alpha20[:, : 2 * window10]),
        "batch_solver": (np.asarray(BATCH_SOLVER.sample_times_s()), *batch),
    }


def reduction(mps, matrix, locations):
    """Per location at 9.3 m/s, 1 - liquid / mean of the conventional helmets [%]."""
    speeds = np.asarray(matrix.speed_m_s)
    index = np.asarray(matrix.location_index)
    top = speeds == speeds.max()
    picks = [np.flatnonzero(top & (index == matrix.location_names.index(loc)))[0] for loc in locations]
    conventional = np.mean([mps[n][picks] for n in CONVENTIONAL_HELMETS], axis=0)
    per_location = 100.0 * (1.0 - mps["liquid"][picks] / conventional)
    return {"mean_pct": float(per_location.mean()), "sd_pct": float(per_location.std(ddof=1))}


def main() -> None:
    began = time.perf_counter()
    matrix = load_test_matrix()
    network = KTHStrainNetwork.shipped()
    top = np.asarray(matrix.speed_m_s) == float(np.max(matrix.speed_m_s))
    per_row = {key: {"mps95": {}, "csdm15": {}, "max_abs_feature_z": {}} for key, _ in ROWS}
    check = {}
    for name in HELMETS:
        pads = helmet_pads(name, matrix)
        _log(f"{name}: simulating 100 ms at 20 kHz and the batch record ({time.perf_counter() - began:.0f} s)")
        long = [np.asarray(x) for x in rotation_records(matrix, pads, LONG_SOLVER)]
        batch = [np.asarray(x) for x in rotation_records(matrix, pads, BATCH_SOLVER)]
        for key, record in records(long, batch).items():
            mps, csdm, z = (np.asarray(x) for x in estimate(network, *(jnp.asarray(r) for r in record)))
            per_row[key]["mps95"][name] = mps
            per_row[key]["csdm15"][name] = csdm
            per_row[key]["max_abs_feature_z"][name] = z
        _log(f"{name}: checking the default row against evaluate_matrix(REPORTING_SOLVER)")
        reported = eqx.filter_jit(evaluate_matrix)(matrix, pads, REPORTING_SOLVER)
        check[name] = float(np.max(np.abs(np.asarray(reported.mps95) - per_row["default"]["mps95"][name])))
    worst = max(check.values())
    _log(f"default row vs evaluate_matrix(REPORTING_SOLVER): max |difference in MPS95| {worst:.2e}")
    if worst > 1e-9:
        raise SystemExit(f"the default record does not reproduce the reported MPS95 (max difference {worst:.2e})")
    rows = []
    for key, label in ROWS:
        values = per_row[key]
        mps = values["mps95"]
        flagged = {n: int(np.sum(values["max_abs_feature_z"][n] > OUT_OF_DISTRIBUTION_Z)) for n in HELMETS}
        rows.append(
            {
                "row": key,
                "record": label,
                "mean_mps95_all_24": {n: float(mps[n].mean()) for n in HELMETS},
                "mean_mps95_9_3_m_s": {n: float(mps[n][top].mean()) for n in HELMETS},
                "mean_csdm15_9_3_m_s": {n: float(values["csdm15"][n][top].mean()) for n in HELMETS},
                "liquid_reduction_9_3_m_s_all": reduction(mps, matrix, matrix.location_names),
                "liquid_reduction_9_3_m_s_shell": reduction(mps, matrix, SHELL),
                "out_of_distribution_tests": flagged,
                "out_of_distribution_total": int(sum(flagged.values())),
                "max_abs_feature_z": float(max(values["max_abs_feature_z"][n].max() for n in HELMETS)),
                "per_test_mps95": {n: mps[n].tolist() for n in HELMETS},
            }
        )
    result = {
        "tests": matrix.test_labels(),
        "out_of_distribution_z": OUT_OF_DISTRIBUTION_Z,
        "default_row_vs_evaluate_matrix_max_abs_difference": worst,
        "seconds": time.perf_counter() - began,
        "rows": rows,
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "strain_conventions.json").write_text(json.dumps(result, indent=2) + "\n")
    (OUT / "strain_conventions.md").write_text(render(result))
    print((OUT / "strain_conventions.md").read_text())
    _log(f"done in {result['seconds']:.0f} s")


def render(result: dict) -> str:
    head = " | ".join(HELMETS)
    lines = [
        "# MPS95 under other record conventions (experiments/strain_conventions.py)",
        "",
        "The KTH-trained network's MPS95 (Zhan et al. 2021) of the five helmets over the 24 NFL tests. "
        "Default: J211 head axes (x forward, y right, z down), 30 ms from first contact at 10 kHz, head at rest, "
        "from REPORTING_SOLVER (matches `evaluate_matrix` to "
        f"{result['default_row_vs_evaluate_matrix_max_abs_difference']:.1e}). Reduction: 1 - liquid / mean of "
        "the four conventional helmets, per location at 9.3 m/s, mean +- sd over locations (all 8; shell R, C, D, "
        f"F). Out of distribution: a feature's |z| against the training spread > {result['out_of_distribution_z']:g} "
        "(tests flagged, of 120).",
        "",
        "## Liquid helmet's reduction and validity",
        "",
        "| row | record | reduction, all 8 | reduction, shell | flagged (of 120) | max feature |z| |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        a, s = r["liquid_reduction_9_3_m_s_all"], r["liquid_reduction_9_3_m_s_shell"]
        lines.append(
            f"| {r['row']} | {r['record']} | {a['mean_pct']:.1f} % +- {a['sd_pct']:.1f} | "
            f"{s['mean_pct']:.1f} % +- {s['sd_pct']:.1f} | {r['out_of_distribution_total']} | "
            f"{r['max_abs_feature_z']:.1f} |"
        )
    for title, key in (("all 24 tests", "mean_mps95_all_24"), ("the 8 tests at 9.3 m/s", "mean_mps95_9_3_m_s")):
        lines += ["", f"## Mean MPS95 over {title}", "", f"| row | {head} |", "|---|" + "---|" * len(HELMETS)]
        for r in result["rows"]:
            lines.append(f"| {r['row']} | " + " | ".join(f"{r[key][n]:.4f}" for n in HELMETS) + " |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
