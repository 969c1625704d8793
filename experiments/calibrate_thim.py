"""Fit THIM's k1, c1, c2 to the paper's energy partition (no source publishes them).

Targets (Vahid Alizadeh et al., arXiv 1910.07722, sec. 2): over its 6 cases
v0 in {5.5, 7.4, 9.3} m/s x D in {30, 50} mm, the optimal (constant) force absorbs
96.24 +- 1.90 % of the impact energy, the brain dampers dissipate 3.42 +- 1.67 % and
0.34 +- 0.23 % is left in the head. The model: A-P masses 0.45 + 4.09 kg (the paper's
front head; assumption: its partition is for the A-P head), F = M v0^2 / (2D) held until
the head stops at t_f = 2D/v0, partition at t_f through the exact ZOH step. The fit runs
Adam on log-parameters through that step; the means carry ten times the weight of the
standard deviations (sample sd, ddof = 1), because a 3-parameter creep-dominated model
cannot match all six moments and the means are the published headline.

Run: python experiments/calibrate_thim.py  (writes helmetopt/data/thim_calibration.json)
"""

import json
import pathlib
import subprocess

import jax
import jax.numpy as jnp
import optax

import helmetopt  # noqa: F401  (float64)
from helmetopt.constants import PAPER_SPEEDS_M_S
from helmetopt.models.head import THIM
from helmetopt.optimize.ocp import PAPER_STROKES_M
from helmetopt.optimize.zoh import constant_force_partition

TARGET_MEAN_PCT = jnp.array([96.24, 3.42, 0.34])
TARGET_SD_PCT = jnp.array([1.90, 1.67, 0.23])
MEAN_WEIGHT = 10.0
START = {"k1_N_m": 1.0e7, "c1_N_s_m": 2.0e4, "c2_N_s_m": 1.0e3}
OUTPUT = pathlib.Path(__file__).resolve().parents[1] / "helmetopt" / "data" / "thim_calibration.json"

SPEEDS = jnp.array([v for _ in PAPER_STROKES_M for v in PAPER_SPEEDS_M_S])
STROKES = jnp.array([d for d in PAPER_STROKES_M for _ in PAPER_SPEEDS_M_S])


def partition_pct(log_params) -> jnp.ndarray:
    """(3, 6) percentages force / brain dampers / residual for the 6 cases."""
    head = THIM.anterior_posterior(**dict(zip(START, jnp.exp(log_params))))
    parts = jax.vmap(lambda v, d: constant_force_partition(head, v, d))(SPEEDS, STROKES)
    return 100 * jnp.stack([parts.force, parts.brain_dampers, parts.residual])


def loss(log_params) -> jnp.ndarray:
    pct = partition_pct(log_params)
    mean_error = (pct.mean(axis=1) - TARGET_MEAN_PCT) / TARGET_SD_PCT
    sd_error = (pct.std(axis=1, ddof=1) - TARGET_SD_PCT) / TARGET_SD_PCT
    return MEAN_WEIGHT * jnp.sum(mean_error**2) + jnp.sum(sd_error**2)


def fit(steps: int = 4000, learning_rate: float = 0.02):
    log_params = jnp.log(jnp.array(list(START.values())))
    optimiser = optax.adam(learning_rate)
    state = optimiser.init(log_params)

    @jax.jit
    def step(log_params, state):
        value, grad = jax.value_and_grad(loss)(log_params)
        updates, state = optimiser.update(grad, state)
        return optax.apply_updates(log_params, updates), state, value

    for _ in range(steps):
        log_params, state, value = step(log_params, state)
    return log_params, float(loss(log_params))


def main() -> None:
    log_params, residual = fit()
    pct = partition_pct(log_params)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    record = {
        "status": "calibrated, not published: fitted to the paper's energy partition",
        "source": "Vahid Alizadeh et al., arXiv 1910.07722 / J Biomech Eng 143(4) 2021, sec. 2 energy partition",
        "method": __doc__.split("\n\n")[1].replace("\n", " "),
        "script": "experiments/calibrate_thim.py",
        "fitted_at_commit": commit,
        "parameters": {name: float(value) for name, value in zip(START, jnp.exp(log_params))},
        "start": START,
        "loss": residual,
        "target_mean_pct": dict(zip(["force", "brain_dampers", "residual"], TARGET_MEAN_PCT.tolist())),
        "target_sd_pct": dict(zip(["force", "brain_dampers", "residual"], TARGET_SD_PCT.tolist())),
        "fitted_mean_pct": dict(zip(["force", "brain_dampers", "residual"], pct.mean(axis=1).tolist())),
        "fitted_sd_pct": dict(zip(["force", "brain_dampers", "residual"], pct.std(axis=1, ddof=1).tolist())),
        "cases": [{"speed_m_s": float(v), "stroke_m": float(d)} for v, d in zip(SPEEDS, STROKES)],
        "per_case_pct": {"force": pct[0].tolist(), "brain_dampers": pct[1].tolist(), "residual": pct[2].tolist()},
    }
    OUTPUT.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps({k: record[k] for k in ("parameters", "loss", "fitted_mean_pct", "fitted_sd_pct")}, indent=2))


if __name__ == "__main__":
    main()
