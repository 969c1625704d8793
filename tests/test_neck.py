"""Hybrid III neck: the 49 CFR 572.33 pendulum corridors, and the bending law's energy."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt  # noqa: F401
from helmetopt.models.neck import HybridIIIHeadNeck, NeckBendingLaw, PlanarNeck
from helmetopt.scenarios.neck_pendulum import MODES, certification_report, load_pendulum_test, pulse_inside_corridor

HEAD_NECK = HybridIIIHeadNeck.from_toml()


@pytest.fixture(scope="module", params=MODES)
def report(request):
    return certification_report(HEAD_NECK, load_pendulum_test(request.param))


def test_pendulum_pulse_stops_the_pendulum_inside_its_corridor(report):
    test = load_pendulum_test(report["mode"])
    assert np.trapezoid(test.pulse_m_s2, test.pulse_time_s) == pytest.approx(test.speed_m_s, rel=1e-12)
    assert pulse_inside_corridor(test)


def test_rotation_and_oc_moment_fall_inside_the_572_33_corridors(report):
    assert report["solver_succeeded"]
    corridor = report["corridor"]
    for key, value in (
        ("peak_rotation_deg", report["peak_rotation_deg"]),
        ("peak_rotation_time_ms", 1e3 * report["peak_rotation_time_s"]),
        ("rotation_zero_time_ms", 1e3 * report["rotation_zero_time_s"]),
        ("peak_moment_N_m", report["peak_moment_N_m"]),
        ("peak_moment_time_ms", 1e3 * report["peak_moment_time_s"]),
        ("moment_zero_time_ms", 1e3 * report["moment_zero_time_s"]),
    ):
        low, high = corridor[key]
        assert low <= value <= high, (report["mode"], key, value, (low, high))
    assert report["inside_corridor"]


def test_load_cell_moment_carries_the_shear_force_over_the_published_lever(report):
    """Upper-neck load cell 0.01778 m below the OC: M_y - 0.01778 F_x is the OC moment,
    and the shear force's share of M_y is a real part of it (not zero)."""
    response = report["response"]
    lever = float(HEAD_NECK.load_cell_to_oc_m)
    assert lever == pytest.approx(0.01778)
    recovered = response.load_cell_moment_N_m - lever * response.shear_force_N
    np.testing.assert_allclose(recovered, response.oc_moment_N_m, rtol=0, atol=1e-9)
    assert float(jnp.max(jnp.abs(lever * response.shear_force_N))) > 1.0


@pytest.mark.slow
def test_a_neck_outside_the_corridor_fails_the_check():
    # A strong float64 like the file's: the flexion report's compiled solve serves it.
    stiff = eqx.tree_at(lambda h: h.sagittal.flexion.stiffness_N_m_rad, HEAD_NECK, jnp.asarray(200.0, dtype=float))
    report = certification_report(stiff, load_pendulum_test("flexion"))
    assert not report["inside_corridor"]
    # A neck 14x stiffer at small angles turns the head round early: the timing fails.
    assert not report["checks"]["peak_rotation_time_ms"]


@pytest.mark.parametrize("lateral_share, flexion_sign", [(0.0, 1.0), (0.0, -1.0), (1.0, 1.0), (0.5, -1.0)])
def test_bending_energy_is_the_integral_of_the_elastic_moment(lateral_share, flexion_sign):
    """The work done on the loading path from 0 to theta equals the stored energy,
    through the smooth blend of the flexion and extension branches."""
    neck = PlanarNeck(HEAD_NECK, lateral_share, flexion_sign)
    for end in (1.2, -1.2):
        angles = jnp.linspace(0.0, end, 20001)
        work = float(jnp.trapezoid(jax.vmap(neck.elastic_moment_N_m)(angles), angles))
        assert work == pytest.approx(float(neck.elastic_energy_J(end)), rel=1e-7)


def test_moment_is_elastic_plus_viscous_while_loading_and_less_while_unloading():
    law = HEAD_NECK.sagittal.flexion
    angle, rate = 0.8, 1e4  # shrink rate 8e3 rad^2/s, 4e3 switch widths: h = r to 2.5e-4 (1 - r)
    loading = float(law.moment_N_m(angle, rate))
    viscous = float(law.damping_N_m_s_rad) * rate
    assert loading == pytest.approx(float(law.elastic_moment_N_m(angle)) + viscous, rel=1e-5)
    unloading_elastic = float(law.moment_N_m(angle, -rate)) + viscous
    expected = float(law.return_fraction * law.elastic_moment_N_m(angle))
    assert unloading_elastic == pytest.approx(expected, abs=1e-3 * expected)


def test_bending_law_is_c1_through_zero_and_dissipates_only():
    neck = PlanarNeck(HEAD_NECK, 0.0, 1.0)
    slope = jax.grad(neck.elastic_moment_N_m)
    # C1 through zero bending: the slope just left and right of zero agrees with the
    # slope at zero to first order in the offset.
    h = 1e-5
    assert float(slope(-h)) == pytest.approx(float(slope(0.0)), rel=1e-2)
    assert float(slope(h)) == pytest.approx(float(slope(0.0)), rel=1e-2)
    fd = (neck.elastic_moment_N_m(h) - neck.elastic_moment_N_m(-h)) / (2 * h)
    assert float(fd) == pytest.approx(float(slope(0.0)), rel=1e-6)
    angles, rates = np.meshgrid(np.linspace(-1.5, 1.5, 61), np.linspace(-40, 40, 61))
    power = jax.vmap(neck.dissipation_power_W)(jnp.ravel(angles), jnp.ravel(rates))
    assert float(jnp.min(power)) >= -1e-12


def test_law_rejects_negative_stiffness():
    with pytest.raises(ValueError, match="stiffness"):
        NeckBendingLaw(-1.0, 0.0, 0.1, 0.5)
