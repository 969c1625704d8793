"""Calibrate the test matrix's assumed geometry to the paper's CM normalisers.

Knobs (all ASSUMED in helmetopt/data/nfl_test_matrix.toml): the engaged liner area,
the common eccentricity scale and the neck's rotational stiffness. Targets: the four
conventional helmets' grand averages over the 24 tests of peak rotational acceleration
4127 rad/s^2, peak rotational velocity 38.0 rad/s and HIC15 208 (paper eq. 8).
Gauss-Newton in log space with forward-difference Jacobians; writes
experiments/out/calibration.json. Run: python experiments/calibrate_matrix.py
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


def main(iterations: int = 6) -> None:
    base = load_test_matrix()
    knobs = np.log([float(base.engaged_area_m2), 1.0, float(base.rig.neck_rotational_stiffness_N_m_rad)])
    history = []
    for it in range(iterations):
        value = grand_averages(with_knobs(base, *np.exp(knobs)))
        residual = np.log(value / TARGETS)
        history.append({"knobs": np.exp(knobs).tolist(), "averages": value.tolist()})
        print(it, np.exp(knobs), value, residual)
        if np.max(np.abs(residual)) < 0.01:
            break
        jac = np.empty((3, 3))
        for j in range(3):
            step = np.zeros(3)
            step[j] = 0.05
            jac[:, j] = (np.log(grand_averages(with_knobs(base, *np.exp(knobs + step))) / TARGETS) - residual) / 0.05
        update = np.linalg.lstsq(jac, -residual, rcond=None)[0]
        knobs = knobs + np.clip(update, -0.5, 0.5)
    OUT.mkdir(exist_ok=True)
    result = {
        "engaged_area_m2": float(np.exp(knobs[0])),
        "eccentricity_scale": float(np.exp(knobs[1])),
        "neck_rotational_stiffness_N_m_rad": float(np.exp(knobs[2])),
        "grand_averages": dict(zip(["peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15"], value.tolist())),
        "targets": dict(zip(["peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15"], TARGETS.tolist())),
        "relative_error": (value / TARGETS - 1).tolist(),
        "history": history,
    }
    (OUT / "calibration.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "history"}, indent=2))


if __name__ == "__main__":
    main()
