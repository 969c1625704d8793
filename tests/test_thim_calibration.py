"""The calibrated THIM reproduces the paper's energy partition (its only published response)."""

import json
from importlib import resources

import jax
import jax.numpy as jnp
import pytest

import helmetopt  # noqa: F401  (float64)
from helmetopt.models import head as head_module
from helmetopt.optimize.ocp import paper_cases
from helmetopt.optimize.zoh import constant_force_partition

PAPER_MEAN_PCT = {"force": 96.24, "brain_dampers": 3.42, "residual": 0.34}


@pytest.mark.slow
def test_calibrated_partition_means_within_0_3_points():
    cases = paper_cases(("ap",))
    parts = jax.vmap(lambda c: constant_force_partition(c.head, c.speed_m_s, c.stroke_m))(cases)
    for name, target in PAPER_MEAN_PCT.items():
        assert float(100 * jnp.mean(getattr(parts, name))) == pytest.approx(target, abs=0.3)


def test_defaults_are_the_recorded_fit():
    record = json.loads(resources.files("helmetopt").joinpath("data/thim_calibration.json").read_text())
    assert record["status"].startswith("calibrated, not published")
    fitted = record["parameters"]
    assert head_module.CALIBRATED_K1_N_M == pytest.approx(fitted["k1_N_m"], rel=1e-3)
    assert head_module.CALIBRATED_C1_N_S_M == pytest.approx(fitted["c1_N_s_m"], rel=1e-3)
    assert head_module.CALIBRATED_C2_N_S_M == pytest.approx(fitted["c2_N_s_m"], rel=1e-3)
    for name, target in PAPER_MEAN_PCT.items():
        assert record["target_mean_pct"][name] == target
