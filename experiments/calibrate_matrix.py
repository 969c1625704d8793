"""Calibrate the test matrix's assumed geometry to the paper's CM normalisers.

Knobs (all ASSUMED in helmetopt/data/nfl_test_matrix.toml): the common eccentricity
scale and the neck's rotational stiffness, fitted by Gauss-Newton in log space
(forward-difference Jacobians) to the four conventional helmets' grand averages over
the 24 tests of peak rotational acceleration 4127 rad/s^2 and peak rotational velocity
38.0 rad/s (paper eq. 8). HIC15 (target 208) depends on the engaged liner area, which
is scanned first; the area with the lowest HIC is kept, because no area reaches 208
(see the README). Writes experiments/out/calibration.json.
Run: python experiments/calibrate_matrix.py
"""

import json
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.metrics.risk import CM_ANGULAR_ACCEL_RAD_S2, CM_ANGULAR_VELOCITY_RAD_S, CM_HIC15
from helmetopt.scenarios import CONVENTIONAL_HELMETS, evaluate_matrix, helmet_pads, load_test_matrix

OUT = Path(__file__).parent / "out"
TARGETS = np.array([CM_ANGULAR_ACCEL_RAD_S2, CM_ANGULAR_VELOCITY_RAD_S, CM_HIC15])
evaluate = eqx.filter_jit(evaluate_matrix)


def with_knobs(matrix, area_m2, eccentricity_scale, neck_rotational_stiffness):
    base = load_test_matrix()
    return eqx.tree_at(
        lambda m: (m.engaged_area_m2, m.eccentricity_m, m.rig.neck_rotational_stiffness_N_m_rad),
        matrix,
        (jnp.asarray(area_m2), base.eccentricity_m * eccentricity_scale, jnp.asarray(neck_rotational_stiffness)),
    )


def grand_averages(matrix) -> np.ndarray:
    rows = []
    for name in CONVENTIONAL_HELMETS:
        r = evaluate(matrix, helmet_pads(name, matrix))
        rows.append([r.peak_angular_accel_rad_s2.mean(), r.peak_angular_velocity_rad_s.mean(), r.hic15.mean()])
    return np.asarray(rows, dtype=float).mean(axis=0)


AREA_SCAN_M2 = (6.0e-3, 8.0e-3, 1.0e-2)


def main(iterations: int = 6) -> None:
    base = load_test_matrix()
    k_rot = float(base.rig.neck_rotational_stiffness_N_m_rad)
    scan = {area: grand_averages(with_knobs(base, area, 1.0, k_rot))[2] for area in AREA_SCAN_M2}
    print("HIC15 grand average by engaged area:", scan)
    area = min(scan, key=scan.get)
    knobs = np.log([1.0, k_rot])
    history = []
    for it in range(iterations):
        value = grand_averages(with_knobs(base, area, *np.exp(knobs)))
        residual = np.log(value[:2] / TARGETS[:2])
        history.append({"knobs": np.exp(knobs).tolist(), "averages": value.tolist()})
        print(it, np.exp(knobs), value, residual, flush=True)
        if np.max(np.abs(residual)) < 0.005:
            break
        jac = np.empty((2, 2))
        for j in range(2):
            step = np.zeros(2)
            step[j] = 0.05
            shifted = grand_averages(with_knobs(base, area, *np.exp(knobs + step)))
            jac[:, j] = (np.log(shifted[:2] / TARGETS[:2]) - residual) / 0.05
        knobs = knobs + np.clip(np.linalg.solve(jac, -residual), -0.7, 0.7)
    OUT.mkdir(exist_ok=True)
    result = {
        "hic15_by_engaged_area_m2": {str(a): float(h) for a, h in scan.items()},
        "engaged_area_m2": area,
        "eccentricity_scale": float(np.exp(knobs[0])),
        "neck_rotational_stiffness_N_m_rad": float(np.exp(knobs[1])),
        "grand_averages": dict(zip(["peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15"], value.tolist())),
        "targets": dict(zip(["peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15"], TARGETS.tolist())),
        "relative_error": (value / TARGETS - 1).tolist(),
        "history": history,
    }
    (OUT / "calibration.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "history"}, indent=2))


if __name__ == "__main__":
    main()
