"""Calibrate the test matrix's assumed geometry to the paper's CM normalisers.

Knobs (all ASSUMED in helmetopt/data/nfl_test_matrix.toml): the common eccentricity
scale, the neck's rotational stiffness and the stiffness of the ram-cap/shell spring
in series with the pad. Targets: the four conventional helmets' grand averages over
the 24 tests of peak rotational acceleration 4127 rad/s^2, peak rotational velocity
38.0 rad/s and HIC15 208 (paper eq. 8; the paper's constants average over all the
helmets it tested). Gauss-Newton on the log residuals in log space with
forward-difference Jacobians. Writes experiments/out/calibration.json; copy the three
values into the data file. Run: python experiments/calibrate_matrix.py
"""

import json
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.metrics.risk import CM_ANGULAR_ACCEL_RAD_S2, CM_ANGULAR_VELOCITY_RAD_S, CM_HIC15
from helmetopt.scenarios import CONVENTIONAL_HELMETS, HELMETS, evaluate_matrix, helmet_pads, load_test_matrix

OUT = Path(__file__).parent / "out"
NAMES = ("peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15")
KNOBS = ("eccentricity_scale", "neck_rotational_stiffness_N_m_rad", "shell_stiffness_N_m")
TARGETS = np.array([CM_ANGULAR_ACCEL_RAD_S2, CM_ANGULAR_VELOCITY_RAD_S, CM_HIC15])
evaluate = eqx.filter_jit(evaluate_matrix)


def with_knobs(base, eccentricity_scale, neck_rotational_stiffness, shell_stiffness):
    """``base`` with the three knobs set (eccentricities scale the data file's values)."""
    return eqx.tree_at(
        lambda m: (m.eccentricity_m, m.rig.neck_rotational_stiffness_N_m_rad, m.shell.stiffness_N_m),
        base,
        (base.eccentricity_m * eccentricity_scale, jnp.asarray(neck_rotational_stiffness), jnp.asarray(shell_stiffness)),
    )


def helmet_averages(matrix, helmets) -> dict[str, np.ndarray]:
    """Per helmet, the averages over the tests of the three CM inputs."""
    out = {}
    for name in helmets:
        r = evaluate(matrix, helmet_pads(name, matrix))
        out[name] = np.array([float(getattr(r, key).mean()) for key in NAMES])
    return out


def grand_averages(matrix) -> np.ndarray:
    return np.mean(list(helmet_averages(matrix, CONVENTIONAL_HELMETS).values()), axis=0)


def main(iterations: int = 6) -> None:
    base = load_test_matrix()
    knobs = np.log([1.0, float(base.rig.neck_rotational_stiffness_N_m_rad), float(base.shell.stiffness_N_m)])
    history = []
    for it in range(iterations):
        value = grand_averages(with_knobs(base, *np.exp(knobs)))
        residual = np.log(value / TARGETS)
        history.append({"knobs": dict(zip(KNOBS, np.exp(knobs).tolist())), "grand_averages": dict(zip(NAMES, value.tolist()))})
        print(it, np.exp(knobs), value, residual, flush=True)
        if np.max(np.abs(residual)) < 0.01:
            break
        jacobian = np.empty((3, 3))
        for j in range(3):
            step = np.zeros(3)
            step[j] = 0.1
            shifted = grand_averages(with_knobs(base, *np.exp(knobs + step)))
            jacobian[:, j] = (np.log(shifted / TARGETS) - residual) / 0.1
        update = np.linalg.lstsq(jacobian, -residual, rcond=None)[0]
        knobs = knobs + np.clip(update, -0.7, 0.7)
    best = min(history, key=lambda h: np.max(np.abs(np.log(np.array(list(h["grand_averages"].values())) / TARGETS))))
    final = with_knobs(base, *best["knobs"].values())
    per_helmet = helmet_averages(final, HELMETS)
    grand = np.array(list(best["grand_averages"].values()))
    result = {
        "knobs": best["knobs"],
        "grand_averages": best["grand_averages"],
        "targets": dict(zip(NAMES, TARGETS.tolist())),
        "relative_error": dict(zip(NAMES, (grand / TARGETS - 1).tolist())),
        "per_helmet_averages": {name: dict(zip(NAMES, values.tolist())) for name, values in per_helmet.items()},
        "history": history,
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "calibration.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "history"}, indent=2))


if __name__ == "__main__":
    main()
