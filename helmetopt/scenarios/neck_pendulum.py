"""The Hybrid III neck certification test (49 CFR 572.33) in simulation.

The head-neck sits on a pendulum that arrives at ``v0`` and is stopped by a prescribed
deceleration pulse ``A(t)`` (docs/model.md section 12). In the pendulum's frame the
head feels ``m A(t)`` along the travel; the neck base is fixed to the pendulum, the OC
translates along the travel on the neck's shear spring (``u``) and the head turns about
the OC (``theta``, top of the head moving along the travel). With ``p(theta)`` the CG's
position from the OC, ``p_x = a r_ant cos(theta) + r_sup sin(theta)`` (``a = +1`` when
the face leads, the flexion test, and ``-1`` when the back of the head leads, the
extension test), Lagrange's equations for ``(u, theta)`` are exact for large angles::

    m u'' + m p_x' theta'' = -k_s u - c_s u' + m A + m p_x theta'^2
    m p_x' u'' + (I + m r^2) theta'' = -M(theta, theta') + m A p_x'

with ``r^2 = r_ant^2 + r_sup^2`` and ``M`` the neck's moment about the OC. Gravity is
left out (its moment about the OC is ~2 N m against corridor moments of 53-108 N m).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validate import require_choice
from ..constants import STANDARD_GRAVITY_M_S2
from ..data_files import parse_toml
from ..models.neck import HybridIIIHeadNeck, builtin_neck_file_text

MODES = ("flexion", "extension")
HORIZON_S = 0.25
"""Simulated time [s]: past the latest corridor event (extension's return through zero
by 174 ms)."""
CORRIDOR_KEYS = (
    "peak_rotation_deg",
    "peak_rotation_time_ms",
    "rotation_zero_time_ms",
    "peak_moment_N_m",
    "peak_moment_time_ms",
    "moment_zero_time_ms",
)
"""The 572.33 corridor quantities checked (times in ms, angles in degrees, N m)."""
NUM_SAMPLES = 2501
"""Output samples (every 0.1 ms) for the peaks and zero crossings."""


class PendulumTest(eqx.Module):
    """One mode's pendulum: speed [m/s], the pulse's knots [s, m/s^2] and the corridors
    (``corridor``: name -> (low, high), times in ms, angles in degrees, moments in N m)."""

    mode: str = eqx.field(static=True)
    speed_m_s: float = eqx.field(static=True)
    pulse_time_s: tuple[float, ...] = eqx.field(static=True)
    pulse_m_s2: tuple[float, ...] = eqx.field(static=True)
    corridor: dict = eqx.field(static=True)

    def deceleration_m_s2(self, time_s):
        """Pulse [m/s^2] at ``time_s``: piecewise linear, zero after its last knot."""
        return jnp.interp(time_s, jnp.asarray(self.pulse_time_s), jnp.asarray(self.pulse_m_s2), right=0.0)


def load_pendulum_test(mode: str, text: str | None = None) -> PendulumTest:
    """The 572.33 test of ``mode`` from the neck file (default: built-in). The pulse's
    knots are scaled so that its integral equals the pendulum's speed."""
    require_choice("neck-certification mode", mode, MODES)
    tables = parse_toml(builtin_neck_file_text() if text is None else text, "neck file")
    table = tables["pendulum"][mode]
    times = np.asarray(table["pulse_time_ms"], dtype=float) * 1e-3
    accel = np.asarray(table["pulse_g"], dtype=float) * STANDARD_GRAVITY_M_S2
    accel = accel * float(table["speed_m_s"]) / np.trapezoid(accel, times)
    corridor = {key: tuple(float(v) for v in table[key]) for key in CORRIDOR_KEYS}
    corridor["pulse"] = {
        "time_ms": list(table["pulse_corridor_time_ms"]),
        "low_g": list(table["pulse_corridor_low_g"]),
        "high_g": list(table["pulse_corridor_high_g"]),
        "max_g": float(table["pulse_max_g"]),
        "below_5g_ms": list(table["pulse_below_5g_ms"]),
    }
    return PendulumTest(mode, float(table["speed_m_s"]), tuple(times.tolist()), tuple(accel.tolist()), corridor)


def pulse_inside_corridor(test: PendulumTest) -> bool:
    """Whether the scaled pulse lies inside its 572.33 corridor (values at 10, 20 and
    30 ms, the ceiling, and the first time below 5 g)."""
    spec = test.corridor["pulse"]
    g = STANDARD_GRAVITY_M_S2
    knots_s, knots_m_s2 = np.asarray(test.pulse_time_s), np.asarray(test.pulse_m_s2)
    at = np.interp(np.asarray(spec["time_ms"]) * 1e-3, knots_s, knots_m_s2) / g
    inside = np.all(at >= spec["low_g"]) and np.all(at <= spec["high_g"])
    fine = np.linspace(0.0, knots_s[-1], 20001)
    pulse_g = np.interp(fine, knots_s, knots_m_s2) / g
    peak_index = int(np.argmax(pulse_g))
    below = fine[peak_index + int(np.argmax(pulse_g[peak_index:] < 5.0))] * 1e3
    low, high = spec["below_5g_ms"]
    return bool(inside and pulse_g.max() <= spec["max_g"] and low <= below <= high)


class PendulumResponse(eqx.Module):
    """Time histories of the pendulum test: head rotation relative to the pendulum
    [rad] (positive in the test's own bending direction: flexion in the flexion test,
    extension in the extension test), OC moment [N m] (the neck's moment against that
    rotation), the shear force [N] the head puts on the neck at the OC along the travel
    and the upper-neck load cell's moment [N m] (``M_y = M_OC + d F_x``)."""

    time_s: jax.Array
    rotation_rad: jax.Array
    oc_moment_N_m: jax.Array
    shear_force_N: jax.Array
    load_cell_moment_N_m: jax.Array
    succeeded: jax.Array

    @classmethod
    def from_solve(cls, times, rotation_rad, oc_moment_N_m, shear_force_N, load_cell_to_oc_m, solution):
        """The response of a solve (:func:`solve_pendulum`) from its histories; the load
        cell's moment follows from the OC moment and the shear."""
        return cls(
            time_s=times,
            rotation_rad=rotation_rad,
            oc_moment_N_m=oc_moment_N_m,
            shear_force_N=shear_force_N,
            load_cell_moment_N_m=oc_moment_N_m + load_cell_to_oc_m * shear_force_N,
            succeeded=solution.result == diffrax.RESULTS.successful,
        )


def solve_pendulum(field, y0, pulse_knots_s) -> tuple[jax.Array, diffrax.Solution]:
    """The output times and the solve of one pendulum model (its ``field(t, y, args)``
    from ``y0``) over the horizon: Tsit5, rtol 1e-8, steps ending at the pulse's knots."""
    times = jnp.linspace(0.0, HORIZON_S, NUM_SAMPLES)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        t0=0.0,
        t1=HORIZON_S,
        dt0=1e-5,
        y0=y0,
        stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10, jump_ts=pulse_knots_s),
        saveat=diffrax.SaveAt(ts=times),
        max_steps=100_000,
        throw=False,
    )
    return times, solution


def simulate_pendulum(head_neck: HybridIIIHeadNeck, test: PendulumTest) -> PendulumResponse:
    """Integrate the test (Tsit5, rtol 1e-8) and sample every 0.1 ms."""
    m, inertia = head_neck.head_mass_kg, head_neck.head_inertia_kg_m2
    require_choice("neck-certification mode", test.mode, MODES)
    lead = {"flexion": 1.0, "extension": -1.0}[test.mode]
    sign = lead  # the test bends the neck in its own direction: phi = lead * theta
    r_ant, r_sup = head_neck.oc_behind_cg_m, head_neck.oc_below_cg_m
    k_s, c_s = head_neck.shear_stiffness_N_m, head_neck.shear_damping_N_s_m

    def oc_moment(theta, rate):
        return sign * head_neck.sagittal.moment_N_m(sign * theta, sign * rate)

    def field(t, y, args):
        u, theta, du, dtheta = y
        p_x = lead * r_ant * jnp.cos(theta) + r_sup * jnp.sin(theta)
        dp_x = -lead * r_ant * jnp.sin(theta) + r_sup * jnp.cos(theta)
        accel = test.deceleration_m_s2(t)
        rhs_u = -k_s * u - c_s * du + m * accel + m * p_x * dtheta**2
        rhs_theta = -oc_moment(theta, dtheta) + m * accel * dp_x
        mass = jnp.array([[m, m * dp_x], [m * dp_x, inertia + m * (r_ant**2 + r_sup**2)]])
        second = jnp.linalg.solve(mass, jnp.stack([rhs_u, rhs_theta]))
        return jnp.stack([du, dtheta, second[0], second[1]])

    times, solution = solve_pendulum(field, jnp.zeros(4), jnp.asarray(test.pulse_time_s))
    u, theta, du, dtheta = solution.ys.T
    moment = oc_moment(theta, dtheta)
    shear = k_s * u + c_s * du
    return PendulumResponse.from_solve(times, theta, moment, shear, head_neck.load_cell_to_oc_m, solution)


def _peak_and_return(time_s: np.ndarray, signal: np.ndarray) -> tuple[float, float, float]:
    """Peak of ``|signal|``, its time and the first time after it that ``signal``
    passes through zero (the horizon if it never does), with times in ms."""
    peak = int(np.argmax(np.abs(signal)))
    after = np.nonzero(np.sign(signal[peak:]) != np.sign(signal[peak]))[0]
    zero = time_s[peak + after[0]] if after.size else time_s[-1]
    return float(np.abs(signal[peak])), float(time_s[peak] * 1e3), float(zero * 1e3)


def corridor_measurements(test: PendulumTest, response: PendulumResponse) -> tuple[dict, dict]:
    """Each 572.33 corridor quantity of ``response`` (times in ms, degrees, N m) and
    whether it lies inside its bounds."""
    time = np.asarray(response.time_s)
    rotation, rotation_time, rotation_zero = _peak_and_return(time, np.degrees(np.asarray(response.rotation_rad)))
    moment, moment_time, moment_zero = _peak_and_return(time, np.asarray(response.oc_moment_N_m))
    measured = {
        "peak_rotation_deg": rotation,
        "peak_rotation_time_ms": rotation_time,
        "rotation_zero_time_ms": rotation_zero,
        "peak_moment_N_m": moment,
        "peak_moment_time_ms": moment_time,
        "moment_zero_time_ms": moment_zero,
    }
    checks = {key: test.corridor[key][0] <= value <= test.corridor[key][1] for key, value in measured.items()}
    return measured, checks


def certification_report(head_neck: HybridIIIHeadNeck, test: PendulumTest) -> dict:
    """Simulate ``test`` and compare each corridor quantity with its bounds."""
    response = eqx.filter_jit(simulate_pendulum)(head_neck, test)
    measured, checks = corridor_measurements(test, response)
    rotation, rotation_time, rotation_zero = (measured[k] for k in CORRIDOR_KEYS[:3])
    moment, moment_time, moment_zero = (measured[k] for k in CORRIDOR_KEYS[3:])
    return {
        "mode": test.mode,
        "pendulum_speed_m_s": test.speed_m_s,
        "peak_rotation_deg": rotation,
        "peak_rotation_time_s": rotation_time * 1e-3,
        "peak_moment_N_m": moment,
        "peak_moment_time_s": moment_time * 1e-3,
        "rotation_zero_time_s": rotation_zero * 1e-3,
        "moment_zero_time_s": moment_zero * 1e-3,
        "corridor": {
            **{key: list(test.corridor[key]) for key in measured},
            "source": "49 CFR 572.33 (Hybrid III 50th neck, pendulum test)",
        },
        "measured": measured,
        "checks": checks,
        "pulse_inside_corridor": pulse_inside_corridor(test),
        "solver_succeeded": bool(response.succeeded),
        "inside_corridor": bool(all(checks.values()) and pulse_inside_corridor(test) and bool(response.succeeded)),
        "response": response,
    }
