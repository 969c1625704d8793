"""Calibrate the test matrix's assumed geometry to the paper's CM normalisers.

Knobs (ASSUMED in helmetopt/data/nfl_test_matrix.toml, then CALIBRATED here): the
common eccentricity scale and the stiffness of the ram-cap/shell spring in series with
the pad. The neck is NOT a knob: it is fixed by the 49 CFR 572.33 corridors
(helmetopt/data/hybrid3_neck.toml, experiments/fit_neck.py). Targets: the four
conventional helmets' grand averages over the 24 tests of peak rotational
acceleration 4127 rad/s^2, peak rotational velocity 38.0 rad/s and HIC15 208 (paper
eq. 8; the paper's constants average over all the helmets it tested). Two knobs for
three targets: Gauss-Newton on the log residuals (least squares), the scale in linear
and the stiffness in log space, with forward-difference Jacobians. Writes
experiments/out/calibration.json; copy the two values into the data file.
Run: python experiments/calibrate_matrix.py   (about a minute on two cores)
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
KNOBS = ("eccentricity_scale", "shell_stiffness_N_m")
TARGETS = np.array([CM_ANGULAR_ACCEL_RAD_S2, CM_ANGULAR_VELOCITY_RAD_S, CM_HIC15])
evaluate = eqx.filter_jit(evaluate_matrix)


def with_knobs(base, eccentricity_scale, shell_stiffness):
    """``base`` with the two knobs set (eccentricities scale ``base``'s values)."""
    return eqx.tree_at(
        lambda m: (m.eccentricity_m, m.shell.stiffness_N_m),
        base,
        (base.eccentricity_m * eccentricity_scale, jnp.asarray(shell_stiffness, dtype=float)),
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


def calibrate(
    base, iterations: int = 10, log=print, grand=grand_averages, start_scale=None, jacobian=None
) -> tuple[dict, list[dict]]:
    """Fit the two knobs on ``base`` (whose eccentricities are the unscaled ones) by
    Levenberg-Marquardt on the log residuals, from ``start_scale`` (default 1) and the
    base's shell stiffness; ``grand(matrix)`` gives the three grand averages. With a
    given ``jacobian`` (3 x 2, of the log residuals in (scale, log stiffness)) the
    iterations are Gauss-Newton steps with that fixed Jacobian instead, one evaluation
    each (for many nearby models, e.g. prior draws). Returns the best knobs and the
    history of every accepted iterate."""
    x = np.array([1.0 if start_scale is None else start_scale, np.log(float(base.shell.stiffness_N_m))])
    steps = np.array([0.05, 0.1])

    def knobs(x):
        return float(x[0]), float(np.exp(x[1]))

    def residual(x):
        return np.log(grand(with_knobs(base, *knobs(x))) / TARGETS)

    r = residual(x)
    history = [{"knobs": dict(zip(KNOBS, knobs(x))), "log_residual": r.tolist()}]
    if jacobian is not None:
        for _ in range(iterations):
            x = x + np.clip(np.linalg.lstsq(jacobian, -r, rcond=None)[0], -0.5, 0.5)
            r = residual(x)
            history.append({"knobs": dict(zip(KNOBS, knobs(x))), "log_residual": r.tolist()})
        best = min(history, key=lambda h: float(np.sum(np.square(h["log_residual"]))))
        return best["knobs"], history
    damping = 1e-2
    for it in range(iterations):
        log(f"calibration {it}: knobs {knobs(x)} log residuals {np.round(r, 4).tolist()}")
        jacobian = np.empty((3, 2))
        for j in range(2):
            shifted = x.copy()
            shifted[j] += steps[j]
            jacobian[:, j] = (residual(shifted) - r) / steps[j]
        history[-1]["jacobian"] = jacobian.tolist()
        normal = jacobian.T @ jacobian
        for _ in range(6):
            update = np.linalg.solve(normal + damping * np.diag(np.diag(normal)), -jacobian.T @ r)
            trial = x + update
            trial_r = residual(trial)
            if trial_r @ trial_r < r @ r:
                x, r, damping = trial, trial_r, damping / 3
                history.append({"knobs": dict(zip(KNOBS, knobs(x))), "log_residual": r.tolist()})
                break
            damping *= 10
        else:
            break
        if np.max(np.abs(update / steps)) < 0.02:
            break
    best = min(history, key=lambda h: float(np.sum(np.square(h["log_residual"]))))
    return best["knobs"], history


def main() -> None:
    base = load_test_matrix()
    base = eqx.tree_at(lambda m: m.eccentricity_m, base, base.eccentricity_m / _data_scale())
    best, history = calibrate(base)
    final = with_knobs(base, *best.values())
    per_helmet = helmet_averages(final, HELMETS)
    grand = np.mean([per_helmet[name] for name in CONVENTIONAL_HELMETS], axis=0)
    result = {
        "knobs": best,
        "grand_averages": dict(zip(NAMES, grand.tolist())),
        "targets": dict(zip(NAMES, TARGETS.tolist())),
        "relative_error": dict(zip(NAMES, (grand / TARGETS - 1).tolist())),
        "per_helmet_averages": {name: dict(zip(NAMES, values.tolist())) for name, values in per_helmet.items()},
        "history": history,
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "calibration.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k != "history"}, indent=2))


def _data_scale() -> float:
    """The eccentricity scale in the data file (undone so the fit starts from the base)."""
    import tomllib
    from importlib import resources

    text = resources.files("helmetopt").joinpath("data", "nfl_test_matrix.toml").read_text()
    return float(tomllib.loads(text)["geometry"]["eccentricity_scale"])


if __name__ == "__main__":
    main()
