"""Rebound of a drop: the coefficient of restitution against physical truths.

For a rate-independent contact whose unloading force is ``r`` times its loading force
(``unloading_factor``), the energy returned is ``r`` times the work put in except near
the turning point, where the factor switches smoothly over the stroke-rate width ``w``.
A first-order analysis of that region (``m v dv = -F f(v) ds`` with F constant there)
gives, for a rigid mass m at impact speed v0,

    e^2 = r + 2 (1 - r) (w / v0)^2 (r I_L + I_U),
    I_L = int_0^inf x (1 - sigma(x)) / (1 - (1 - r)(1 - sigma(x))) dx,
    I_U = int_0^inf x (1 - sigma(x)) / (r + (1 - r)(1 - sigma(x))) dx,

independent of the shape of F(s); neglected terms are O((w/v0)^4) and
exp(-e v0 / w), both far below 1 % of the correction at the speeds used here.
"""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import Array, Float
from readme_examples import run_commands
from scipy.integrate import quad

import helmetopt  # noqa: F401
from helmetopt.cli import main
from helmetopt.cli._drops import _drop_summary, simulate_drop
from helmetopt.models.head import THIM, RigidHead
from helmetopt.models.lossy_spring import LossySpring
from helmetopt.models.pads import AbstractPad, FluidDamper
from helmetopt.models.pads.crush import UNLOADING_RATE_WIDTH_M_S
from helmetopt.scenarios.drop import REPORTING_DROP_SETTINGS, DropImpact, summarise
from helmetopt.scenarios.pad_drop import (
    DROP_SPEEDS_M_S,
    built_in_pad_choice,
    drop_pad_choice,
    pad_drop_restitution,
    simulate_pad_drop,
)

SAMPLES_256 = REPORTING_DROP_SETTINGS._replace(num_samples=256).solver()
"""The drop's default solver with 256 samples: the rebound needs no finer grid."""

MASS_KG = 5.0


class SpringPad(AbstractPad):
    """A LossySpring as the pad, with a stroke long enough never to bottom out."""

    spring: LossySpring
    max_stroke_m: Float[Array, ""]

    def force_N(self, stroke_m, stroke_rate_m_s):
        return self.spring.force_N(stroke_m, stroke_rate_m_s)


_drop = eqx.filter_jit(lambda impact, v: summarise(impact.simulate(v)))


def drop(head, pad, speed_m_s):
    summary = _drop(DropImpact(head, pad, solver=SAMPLES_256), jnp.asarray(speed_m_s, dtype=float))
    assert bool(summary.solver_succeeded) and bool(summary.impact_ended)
    return summary


def spring_pad(stiffness_N_m, return_fraction):
    return SpringPad(LossySpring(stiffness_N_m, return_fraction), jnp.asarray(1.0))


def predicted_restitution_squared(r, speed_m_s, width_m_s=UNLOADING_RATE_WIDTH_M_S):
    def one_minus_sigmoid(x):
        return 1.0 / (1.0 + np.exp(x))

    i_load = quad(lambda x: x * one_minus_sigmoid(x) / (1 - (1 - r) * one_minus_sigmoid(x)), 0, 80)[0]
    i_unload = quad(lambda x: x * one_minus_sigmoid(x) / (r + (1 - r) * one_minus_sigmoid(x)), 0, 80)[0]
    return r + 2 * (1 - r) * (width_m_s / speed_m_s) ** 2 * (r * i_load + i_unload)


@pytest.mark.slow
def test_rigid_mass_on_fluid_damper_does_not_rebound():
    # F = 0 for v <= 0: nothing pushes the mass back, so it never leaves the damper.
    # The pad drop's liquid piece (a 5 kg mass on 35 mm), as pad_drop_restitution drops
    # it: the compile of the test below and of tests/test_pads.py's drops.
    for speed in (3.2, 5.5):
        summary = simulate_pad_drop(drop_pad_choice("liquid"), speed, num_samples=256)
        assert bool(summary.solver_succeeded) and bool(summary.impact_ended)
        assert not bool(summary.bottomed_out)
        assert float(summary.restitution) < 1e-6
        assert not bool(summary.separated)


@pytest.mark.slow
def test_thim_on_fluid_damper_rebounds_only_with_energy_left_in_the_head():
    # The damper only dissipates; what pushes the head back is the energy its
    # brain-skull coupling still holds, so the rebound's kinetic energy cannot exceed
    # the head's mechanical energy at the end of the free response (before separation).
    # ``helmetopt drop``'s compiled THIM drop (tests/test_cli_drop.py's THIM drops; one
    # worker runs both files, conftest.SHARED_COMPILES).
    head, speed = THIM.anterior_posterior(), 5.5
    pad = FluidDamper.constant_force(head.total_mass_kg, 0.035)
    summary = simulate_drop(head, pad, speed, "drop-thim-ap-liquid")
    e = float(summary.restitution)
    rebound_energy = 0.5 * float(head.total_mass_kg) * (e * speed) ** 2
    assert 0.0 < e < 1.0
    assert float(summary.rebound_end_s) > float(summary.duration_s) + 0.02
    assert rebound_energy <= float(summary.residual_energy_J) * (1 + 1e-6)
    # Without its rebound solve (the optimiser's drops) the drop is the same up to the
    # stop and through the free response, and says it has no rebound. The same solves in
    # two programs: XLA may round their shared part differently (it does at the suite's
    # optimisation level, tests/xla_level.py), and the free response's ~1000 steps carry
    # that round-off (seen: 8e-11 relative in the brain's small relative displacement);
    # 1e-9 allows it with a margin of ten.
    impact = DropImpact(head, built_in_pad_choice(pad), solve_rebound=False)
    alone = eqx.filter_jit(_drop_summary)(impact, jnp.asarray(speed))
    rebound = {"rebound_speed_m_s", "restitution", "separated", "rebound_end_s"}
    # An energy [J] is a balance of the impact's energy, so its round-off is relative to that.
    impact_energy_J = float(summary.initial_energy_J)
    for name, value in vars(summary).items():
        if name not in rebound | {"history"}:
            atol = 1e-12 * impact_energy_J if name.endswith("_J") else 0
            np.testing.assert_allclose(alone[name], value, rtol=1e-9, atol=atol, err_msg=name)
    for name, value in summary.history.items():
        # A sample's round-off is relative to its series' largest value (the force near the stop is small).
        atol = 1e-12 * np.max(np.abs(value))
        np.testing.assert_allclose(alone["history"][name], value, rtol=1e-9, atol=atol, err_msg=name)
    assert np.isnan([alone["restitution"], alone["rebound_speed_m_s"], alone["rebound_end_s"]]).all()
    assert not bool(alone["separated"])


@pytest.mark.slow
def test_elastic_spring_returns_all_the_impact_energy():
    k, speed = 1.0e5, 5.0
    summary = drop(RigidHead(MASS_KG), spring_pad(k, 1.0), speed)
    assert bool(summary.separated)
    assert float(summary.restitution) ** 2 == pytest.approx(1.0, abs=1e-6)
    # Contact lasts half a period of m on k (longer by the C1 onset, ~w_s/s_max ~ 0.6 %),
    # and it ends within the free-response window: found by a solve from the stop.
    assert float(summary.rebound_end_s) == pytest.approx(np.pi * np.sqrt(MASS_KG / k), rel=0.02)
    assert float(summary.rebound_end_s) < float(summary.duration_s) + 0.02


@pytest.mark.slow
def test_bottoming_contact_alone_is_elastic():
    # A spring pad of zero stiffness: no pad force, and the same compiled drop as the
    # spring pads above.
    summary = drop(RigidHead(MASS_KG), SpringPad(LossySpring(0.0, 1.0), jnp.asarray(0.01)), 3.0)
    assert bool(summary.bottomed_out) and bool(summary.separated)
    assert float(summary.restitution) ** 2 == pytest.approx(1.0, abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("r", [0.2, 0.5])
@pytest.mark.parametrize("speed", [3.0, 6.0])
def test_lossy_spring_restitution_is_sqrt_of_return_fraction(r, speed):
    e = float(drop(RigidHead(MASS_KG), spring_pad(1.0e5, r), speed).restitution)
    assert e == pytest.approx(np.sqrt(r), abs=2e-3)
    # The deviation is the smooth switch's, of the predicted size: 1.3e-4..1.3e-3 in
    # e^2 here, against ~1e-9 from the solver; the terms neglected in the prediction are
    # (w/v0)^2 <= 3e-4 of it, so 0.1 % is a fair tolerance (measured: <= 1e-4).
    correction = predicted_restitution_squared(r, speed) - r
    assert e**2 - r == pytest.approx(correction, rel=1e-3)


@pytest.mark.slow
def test_pad_drop_restitution_per_technology():
    result = pad_drop_restitution(("cone", "liquid"))
    assert set(result) == {"cone", "liquid"}
    assert all(len(values) == len(DROP_SPEEDS_M_S) for values in result.values())
    assert max(result["liquid"]) < 1e-6
    # The cone law is rate-independent: e^2 is its return fraction (0.3) plus the switch.
    for speed, e in zip(DROP_SPEEDS_M_S, result["cone"]):
        assert e**2 == pytest.approx(predicted_restitution_squared(0.3, speed), abs=1e-5)


def _run_json(capsys, *args):
    assert main(["drop", *args, "--json"]) == 0
    out = capsys.readouterr().out
    assert len(out.strip().splitlines()) == 1
    return json.loads(out)


@pytest.mark.slow
def test_cli_json_reports_restitution(capsys):
    # The cone, as in the text test below (one compiled drop): rate-independent, so e^2
    # is its return fraction 0.3 plus the smooth switch's correction.
    cone = _run_json(capsys, "--pad", "cone", "--speed", "5.5", "--stroke", "0.035")
    assert cone["restitution"] ** 2 == pytest.approx(predicted_restitution_squared(0.3, 5.5), abs=1e-5)
    assert cone["separated"] is True
    assert cone["rebound_speed_m_s"] == pytest.approx(5.5 * cone["restitution"], rel=1e-12)
    liquid = _run_json(capsys, "--pad", "liquid", "--speed", "5.5", "--stroke", "0.035")
    assert 0.0 <= liquid["restitution"] < 1e-6 and liquid["separated"] is False


@pytest.mark.slow
def test_the_readme_s_foam_drop_runs(capsys):
    """The README's conventional-pad drop, on the foam drop program of the test above."""
    (out,) = run_commands("helmetopt drop --pad foam", capsys)
    assert "restitution" in out


@pytest.mark.slow
def test_cli_text_reports_restitution(capsys):
    assert main(["drop", "--pad", "cone", "--speed", "4.2", "--stroke", "0.035"]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if "restitution" in line)
    assert float(line.split()[1]) == pytest.approx(np.sqrt(0.3), abs=2e-3)
    assert "separated at" in line
