"""BrIC and DAMAGE against hand values and an independent ODE integration."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import helmetopt  # noqa: F401  (float64)
from helmetopt._validate import InputError
from helmetopt.metrics.brain import DAMAGE_J211_SIGNS, DamageModel, brain_injury_criterion, bric_risk, damage

BETA = 2.9903
REFERENCE_SIGNS = np.array([1.0, 1.0, -1.0])
"""UVA-CAB/DAMAGE v2.0 integrates ``(x, y, -z)`` of its J211 input (its damage.py)."""


def test_bric_of_pulses_with_known_peaks():
    time_s = np.linspace(0.0, 0.04, 401)
    pulse = np.sin(np.pi * time_s / 0.04)  # peak 1 at the middle sample
    omega = np.stack([30.0 * pulse, -45.0 * pulse, 10.0 * pulse**2], axis=1)
    expected = np.sqrt((30 / 66.25) ** 2 + (45 / 56.45) ** 2 + (10 / 42.87) ** 2)
    assert float(brain_injury_criterion(omega)) == pytest.approx(expected, rel=1e-14)
    on_one_axis = np.zeros((5, 3))
    on_one_axis[2, 2] = -42.87
    assert float(brain_injury_criterion(on_one_axis)) == pytest.approx(1.0, rel=1e-15)


@pytest.mark.parametrize("level, scale", [("AIS1+", 0.120), ("AIS2+", 0.602)])
def test_bric_risk_is_one_minus_1_over_e_at_the_weibull_scale(level, scale):
    assert float(bric_risk(scale, level)) == pytest.approx(1 - np.exp(-1), rel=1e-14)
    assert float(bric_risk(0.0, level)) == 0.0
    # Weibull with shape 2.84: halving BrIC multiplies -log(1 - P) by 2^-2.84.
    ratio = np.log1p(-float(bric_risk(scale / 2, level))) / np.log1p(-float(bric_risk(scale, level)))
    assert ratio == pytest.approx(2**-2.84, rel=1e-12)


def test_bric_risk_rejects_an_unknown_level():
    with pytest.raises(InputError, match="AIS3"):
        bric_risk(0.5, "AIS3+")


@pytest.mark.slow
def test_slowly_applied_constant_acceleration_gives_the_static_deflection():
    model = DamageModel()
    time_s = np.arange(3001) * 1e-3  # 3 s; the discretisation is exact at any step
    alpha = np.array([3000.0, -2000.0, 5000.0])
    # Quintic smootherstep rise over 2 s, then hold: the dynamic lag beyond the static
    # deflection is of order (jerk of the rise) / omega^3 ~ 1e-6 relative.
    x = np.clip(time_s / 2.0, 0.0, 1.0)
    history = (6 * x**5 - 15 * x**4 + 10 * x**3)[:, None] * alpha
    static = np.linalg.solve(np.asarray(model.stiffness_per_s2), REFERENCE_SIGNS * alpha)
    delta = np.asarray(model.displacement(1e-3, history))
    np.testing.assert_allclose(delta[-1], static, rtol=1e-9)
    assert float(damage(time_s, history)) == pytest.approx(BETA * np.linalg.norm(static), rel=1e-5)


def test_step_on_the_uncoupled_axis_overshoots_like_a_damped_oscillator():
    # kxy = kyz = 0 leaves y alone: delta_y'' + a1 kyy delta_y' + kyy delta_y = alpha_y.
    kyy, a1 = 23493.0, 0.0059148
    zeta = a1 * np.sqrt(kyy) / 2
    time_s = np.arange(5001) * 1e-5
    history = np.zeros((time_s.size, 3))
    history[:, 1] = 4000.0  # a step at t = 0: constant from the first sample
    overshoot = np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    expected = BETA * 4000.0 / kyy * (1 + overshoot)
    assert float(damage(time_s, history)) == pytest.approx(expected, rel=1e-6)


@pytest.mark.slow
def test_first_order_hold_is_exact_against_a_tight_reference_integration():
    model = DamageModel()
    step_s = 1e-3  # coarse on purpose: the discretisation is exact for piecewise-linear input
    ts = np.arange(41) * step_s
    rng = np.random.default_rng(1)
    alpha = rng.normal(scale=3000.0, size=(ts.size, 3)) * np.sin(np.pi * ts / ts[-1])[:, None]
    ours = np.asarray(model.displacement(step_s, alpha))

    stiffness = model.stiffness_per_s2
    damping = model.damping_per_stiffness_s * stiffness
    drive = diffrax.LinearInterpolation(ts=jnp.asarray(ts), ys=jnp.asarray(alpha))

    def field(t, state, args):
        delta, rate = state[:3], state[3:]
        return jnp.concatenate([rate, REFERENCE_SIGNS * drive.evaluate(t) - damping @ rate - stiffness @ delta])

    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Dopri8(),
        t0=ts[0],
        t1=ts[-1],
        dt0=1e-5,
        y0=jnp.zeros(6),
        saveat=diffrax.SaveAt(ts=jnp.asarray(ts)),
        stepsize_controller=diffrax.ClipStepSizeController(
            diffrax.PIDController(rtol=1e-13, atol=1e-16), jump_ts=jnp.asarray(ts)
        ),
        max_steps=100_000,
    )
    reference = np.asarray(solution.ys)[:, :3]
    scale = np.max(np.abs(reference))
    assert np.max(np.abs(ours - reference)) <= 1e-8 * scale


def _published_stiffness_per_s2():
    """Gabler et al. 2019's K written out here, not taken from DamageModel."""
    kxx, kyy, kzz, kxz = 32142.0, 23493.0, 16935.0, 1636.3
    return np.array([[kxx + kxz, 0.0, -kxz], [0.0, kyy, 0.0], [-kxz, 0.0, kzz + kxz]])


def _independent_damage(time_s, pulse, duration_s, signs):
    """DAMAGE of ``a(t) = pulse(t) * (1, 0, 1)`` (J211) by scipy's DOP853 on
    ``x'' + C x' + K x = -signs * a(t)``, ``C = a1 K``, unit masses, sampled where
    ``time_s`` is. The forcing's overall sign (inertial loading here; the reference
    code uses +) flips ``x`` and leaves ``|x|`` as it is; ``signs`` sets the relative
    sign of z and x, which is what kxz couples. Two solves, split at the end of the
    pulse, so that no step straddles the kink in ``a'``."""
    stiffness = _published_stiffness_per_s2()
    damping = 0.0059148 * stiffness
    direction = signs * np.array([1.0, 0.0, 1.0])

    def field(t, state):
        x, rate = state[:3], state[3:]
        return np.concatenate([rate, -direction * pulse(t) - damping @ rate - stiffness @ x])

    during, after = time_s[time_s <= duration_s], time_s[time_s > duration_s]
    first = solve_ivp(
        field, (0.0, duration_s), np.zeros(6), method="DOP853", t_eval=during, dense_output=True, rtol=1e-12, atol=1e-15
    )
    second = solve_ivp(
        field, (duration_s, time_s[-1]), first.sol(duration_s), method="DOP853", t_eval=after, rtol=1e-12, atol=1e-15
    )
    displacement = np.concatenate([first.y[:3], second.y[:3]], axis=1)
    assert first.success and second.success
    return BETA * np.max(np.linalg.norm(displacement, axis=0))


def test_damage_of_a_combined_x_z_pulse_follows_the_reference_implementation():
    """5000 rad/s^2, 10 ms half-sine on x and z together (J211 axes), 50 ms sampled at
    0.01 ms. damage() against an independent solve with the reference code's sign
    convention (z negated). damage() is exact for the piecewise-linear interpolant of
    the samples; the half-sine departs from it by at most ``h^2 / 8 |a''|``, i.e.
    ``(pi h / T)^2 / 8 = 1.2e-6`` of the amplitude, and DOP853 at rtol 1e-12 adds
    nothing visible: agreement to 1e-5 leaves an eightfold margin."""
    duration_s, amplitude = 0.010, 5000.0
    time_s = np.arange(5001) * 1e-5

    def pulse(t):
        return amplitude * np.sin(np.pi * t / duration_s) if t <= duration_s else 0.0

    samples = np.array([pulse(t) for t in time_s])
    alpha = np.stack([samples, np.zeros_like(samples), samples], axis=1)
    ours = float(damage(time_s, alpha))
    reference = _independent_damage(time_s, pulse, duration_s, REFERENCE_SIGNS)
    assert ours == pytest.approx(reference, rel=1e-5)
    # Keeping z as it is puts x and z in phase, where the coupling kxz softens the x-z
    # block: v^T K v / |v|^2 is (kxx + kzz)/2 for v = (1, 1) and 2 kxz more for (1, -1).
    # So the in-phase response is larger, by between the impulsive (pulse much shorter
    # than the period, |x| ~ 1/sqrt(k)) and the quasi-static (|x| ~ 1/k) estimates of
    # that stiffness ratio: the sign convention is not a detail for combined x/z input.
    unnegated = _independent_damage(time_s, pulse, duration_s, np.ones(3))
    k = _published_stiffness_per_s2()
    ratio = 1 + 4 * -k[0, 2] / (k[0, 0] + k[2, 2] - 2 * -k[0, 2])  # 1 + 4 kxz / (kxx + kzz)
    assert np.sqrt(ratio) < unnegated / reference < ratio
    assert float(DamageModel()(time_s, alpha * REFERENCE_SIGNS)) == pytest.approx(unnegated, rel=1e-5)
    assert DAMAGE_J211_SIGNS == tuple(REFERENCE_SIGNS)


def test_damage_ignores_the_sign_of_one_uncoupled_axis_or_of_all_three():
    """With kxy = kyz = 0, flipping y, or x and z together, or all three axes, gives
    the same |delta|: only the relative sign of x and z matters."""
    time_s = np.arange(2001) * 1e-5
    rng = np.random.default_rng(3)
    alpha = rng.normal(scale=3000.0, size=(time_s.size, 3)) * np.sin(np.pi * time_s / time_s[-1])[:, None]
    value = float(damage(time_s, alpha))
    for signs in ([1, -1, 1], [-1, 1, -1], [-1, -1, -1]):
        assert float(damage(time_s, alpha * np.array(signs, dtype=float))) == pytest.approx(value, rel=1e-12)
    assert abs(float(damage(time_s, alpha * np.array([1.0, 1.0, -1.0]))) / value - 1) > 1e-3


@pytest.mark.slow
def test_damage_is_jittable_and_its_gradient_matches_finite_differences():
    time_s = np.arange(301) * 1e-4
    rng = np.random.default_rng(2)
    alpha = rng.normal(scale=2000.0, size=(time_s.size, 3)) * np.sin(np.pi * time_s / time_s[-1])[:, None]
    direction = rng.normal(size=alpha.shape)
    gradient = jax.jit(jax.grad(lambda a: damage(time_s, a)))(jnp.asarray(alpha))
    step = 1e-3
    finite = (damage(time_s, alpha + step * direction) - damage(time_s, alpha - step * direction)) / (2 * step)
    assert float(jnp.vdot(gradient, direction)) == pytest.approx(float(finite), rel=1e-6)


def test_damage_rejects_non_uniform_sampling():
    time_s = np.array([0.0, 1e-4, 2e-4, 4e-4])
    with pytest.raises(InputError, match="not uniform"):
        damage(time_s, np.zeros((4, 3)))
