"""Rotational brain injury metrics: BrIC (Takhounts et al. 2013) and DAMAGE (Gabler,
Crandall, Panzer 2019).

Axes: every vector input is in the SAE J211 head frame, origin at the head's centre of
gravity, x forward (out of the face), y to the head's right, z down (towards the neck),
right-handed, as measured head kinematics are reported. BrIC takes ``|w_i|`` per axis
and is blind to the signs; DAMAGE is not (its xz spring couples the two axes) and
follows the DAMAGE authors' reference implementation, which negates z of J211 input
before integrating (:data:`DAMAGE_J211_SIGNS`). Data in another frame must be turned
into J211 first; e.g. a frame with x forward, y left, z up is J211 with y and z negated.
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError, require_choice, require_positive
from .kinematics import resultant
from .sampling import uniform_sample_interval_s

BRIC_CRITICAL_ANGULAR_VELOCITY_RAD_S = (66.25, 56.45, 42.87)
"""Takhounts et al., Stapp Car Crash J 57 (2013): critical wx, wy, wz (J211 axes),
averaged over the CSDM- and MPS-based values."""

DAMAGE_J211_SIGNS = (1.0, 1.0, -1.0)
"""Signs applied to J211 angular acceleration before the DAMAGE system is integrated:
the DAMAGE authors' reference implementation (UVA-CAB/DAMAGE v2.0, ``damage.py``)
integrates ``(x, y, -z)`` of its J211 input. The kxz spring couples x and z, so this
relative sign changes DAMAGE for any input with both (a 5000 rad/s^2, 10 ms half-sine
on x and z together: 0.443, against 0.490 with z kept); y is uncoupled and its sign
never matters."""

BRIC_WEIBULL_SHAPE = 2.84
BRIC_WEIBULL_SCALE = {"AIS1+": 0.120, "AIS2+": 0.602}
"""Takhounts et al. 2013, MPS-based risk ``P = 1 - exp(-(BrIC / scale)^2.84)``."""


def brain_injury_criterion(
    angular_velocity_rad_s: Float[ArrayLike, "t 3"],
    critical_rad_s: Sequence[float] = BRIC_CRITICAL_ANGULAR_VELOCITY_RAD_S,
) -> Float[Array, ""]:
    """BrIC = ``sqrt(sum_i (max_t |w_i| / w_iC)^2)`` (Takhounts et al. 2013), dimensionless.

    ``angular_velocity_rad_s`` is [t, 3] in rad/s about the J211 head axes (x forward,
    y right, z down); each axis enters by its peak magnitude, so the signs (and hence a
    frame that only flips axes) do not matter, but the axis order does.
    """
    omega = jnp.asarray(angular_velocity_rad_s, dtype=float)
    if omega.ndim != 2 or omega.shape[1] != 3:
        raise InputError(f"angular_velocity_rad_s must have shape [t, 3], got {omega.shape}")
    if np.shape(critical_rad_s) != (3,):
        raise InputError(f"critical_rad_s must give 3 critical angular velocities [rad/s], got {critical_rad_s!r}")
    require_positive("BrIC critical angular velocities critical_rad_s [rad/s]", critical_rad_s)
    return _bric(omega, jnp.asarray(critical_rad_s, dtype=float))


@jax.jit
def _bric(omega, critical_rad_s):
    return resultant(jnp.max(jnp.abs(omega), axis=0) / critical_rad_s)


def bric_risk(bric: Float[ArrayLike, "*n"], level: str = "AIS2+") -> Float[Array, "*n"]:
    """Probability of a brain injury of ``level`` (AIS1+ or AIS2+) from BrIC.

    Weibull ``1 - exp(-(BrIC / scale)^2.84)``, scale 0.120 (AIS1+) or 0.602 (AIS2+)
    (Takhounts et al. 2013).
    """
    require_choice("BrIC risk level", level, BRIC_WEIBULL_SCALE)
    ratio = jnp.maximum(jnp.asarray(bric, dtype=float), 0.0) / BRIC_WEIBULL_SCALE[level]
    return -jnp.expm1(-(ratio**BRIC_WEIBULL_SHAPE))


def coupled_stiffness_matrix(
    kxx: float, kyy: float, kzz: float, kxy: float, kyz: float, kxz: float
) -> Float[Array, "3 3"]:
    """Stiffness matrix of three unit masses coupled by springs (Gabler et al. 2019)."""
    return jnp.array(
        [
            [kxx + kxy + kxz, -kxy, -kxz],
            [-kxy, kxy + kyy + kyz, -kyz],
            [-kxz, -kyz, kxz + kyz + kzz],
        ],
        dtype=float,
    )


class DamageModel(eqx.Module):
    """DAMAGE: ``delta'' + C delta' + K delta = S alpha(t)``, ``C = a1 K``, unit masses.

    Gabler, Crandall, Panzer, Ann Biomed Eng 47 (2019), doi 10.1007/s10439-018-02179-9:
    kxx 32142, kyy 23493, kzz 16935, kxz 1636.3, kxy = kyz = 0 [N/m with m = 1 kg, i.e.
    1/s^2], a1 0.0059148 s, DAMAGE = 2.9903 max_t |delta(t)|, a predictor of MPS.
    ``alpha`` is the head's angular acceleration [rad/s^2] in SAE J211 head axes (x
    forward, y right, z down) and ``S = diag(1, 1, -1)`` (:data:`DAMAGE_J211_SIGNS`), as in
    the authors' reference implementation; ``delta`` is in the axes it integrates in (J211
    x, y and -z). The system starts at rest. The reference steps Newmark's average
    acceleration on the data's samples; this class integrates the same system exactly
    for piecewise-linear ``alpha`` (:meth:`step_matrices`).
    """

    stiffness_per_s2: Float[Array, "3 3"]
    damping_per_stiffness_s: Float[Array, ""]
    displacement_to_damage: Float[Array, ""]

    def __init__(
        self,
        kxx: float = 32142.0,
        kyy: float = 23493.0,
        kzz: float = 16935.0,
        kxy: float = 0.0,
        kyz: float = 0.0,
        kxz: float = 1636.3,
        a1_s: float = 0.0059148,
        beta: float = 2.9903,
    ):
        self.stiffness_per_s2 = coupled_stiffness_matrix(kxx, kyy, kzz, kxy, kyz, kxz)
        self.damping_per_stiffness_s = jnp.asarray(a1_s, dtype=float)
        self.displacement_to_damage = jnp.asarray(beta, dtype=float)

    def step_matrices(self, sample_interval_s: ArrayLike):
        """Exact first-order-hold step of the state ``[delta, delta']``.

        For ``alpha`` linear between samples, ``z[k+1] = Phi z[k] + G0 alpha[k] +
        G1 (alpha[k+1] - alpha[k])`` with the blocks of ``expm(h [[A, B, 0], [0, 0, I],
        [0, 0, 0]])``: the extra states carry the input and its constant slope.
        """
        h = jnp.asarray(sample_interval_s, dtype=float)
        eye, zero = jnp.eye(3), jnp.zeros((3, 3))
        damping = self.damping_per_stiffness_s * self.stiffness_per_s2
        augmented = jnp.block(
            [
                [zero, eye, zero, zero],
                [-self.stiffness_per_s2, -damping, eye, zero],
                [zero, zero, zero, eye],
                [zero, zero, zero, zero],
            ]
        )
        exponential = jax.scipy.linalg.expm(h * augmented)
        return exponential[:6, :6], exponential[:6, 6:9], exponential[:6, 9:] / h

    def displacement(
        self, sample_interval_s: ArrayLike, angular_accel_rad_s2: Float[ArrayLike, "t 3"]
    ) -> Float[Array, "t 3"]:
        """``delta`` at every sample of a uniform grid, exact for piecewise-linear ``alpha``
        (J211 axes in; ``delta`` in J211 x, y, -z, see the class docstring)."""
        alpha = jnp.asarray(angular_accel_rad_s2, dtype=float)
        if alpha.ndim != 2 or alpha.shape[1] != 3:
            raise InputError(f"angular_accel_rad_s2 must have shape [t, 3], got {alpha.shape}")
        return _damage_displacement(_damage_step_matrix(self, jnp.asarray(sample_interval_s, dtype=float)), alpha)

    def __call__(
        self, time_s: Float[ArrayLike, " t"], angular_accel_rad_s2: Float[ArrayLike, "t 3"]
    ) -> Float[Array, ""]:
        """DAMAGE (dimensionless, predicts MPS): ``beta max |delta|`` over the samples.

        ``angular_accel_rad_s2`` [t, 3] is in J211 head axes (x forward, y right, z down).
        ``time_s`` must be uniform (see :func:`uniform_sample_interval_s`). The peak of
        ``|delta|`` between samples can exceed the sampled one by about
        ``(omega_n h)^2 / 8`` relative (natural frequencies up to 184 rad/s): 4e-5 at 0.1 ms.
        """
        shape_t, shape_a = jnp.shape(time_s), jnp.shape(angular_accel_rad_s2)
        if len(shape_t) != 1 or shape_a != (*shape_t, 3):
            raise InputError(
                f"DAMAGE needs time_s [t] and angular_accel_rad_s2 [t, 3] of one length, got shapes {list(shape_t)} "
                f"and {list(shape_a)}"
            )
        step_matrix = _damage_step_matrix(self, uniform_sample_interval_s(time_s))
        return _peak_damage(self.displacement_to_damage, step_matrix, jnp.asarray(angular_accel_rad_s2, dtype=float))


@eqx.filter_jit
def _damage_step_matrix(model: DamageModel, sample_interval_s) -> Float[Array, "6 12"]:
    """``[Phi, G0 - G1, G1]`` of :meth:`DamageModel.step_matrices`, so that a step is one
    product with ``[z, alpha_k, alpha_k+1]`` (a scan step costs a kernel launch per
    product, which dominates at 6 states). Its own program: the same for every record
    length."""
    transition, hold, ramp = model.step_matrices(sample_interval_s)
    return jnp.concatenate([transition, hold - ramp, ramp], axis=1)


@jax.jit
def _damage_displacement(step_matrix, alpha) -> Float[Array, "t 3"]:
    """``delta`` of a checked J211 record, from :func:`_damage_step_matrix`."""
    alpha = alpha * jnp.asarray(DAMAGE_J211_SIGNS)

    def step(state, inputs):
        now, later = inputs
        state = step_matrix @ jnp.concatenate([state, now, later])
        return state, state[:3]

    _, later_displacements = jax.lax.scan(step, jnp.zeros(6), (alpha[:-1], alpha[1:]))
    return jnp.concatenate([jnp.zeros((1, 3)), later_displacements])


@jax.jit
def _peak_damage(displacement_to_damage, step_matrix, alpha) -> Float[Array, ""]:
    return displacement_to_damage * jnp.max(resultant(_damage_displacement(step_matrix, alpha)))


def damage(time_s: Float[ArrayLike, " t"], angular_accel_rad_s2: Float[ArrayLike, "t 3"]) -> Float[Array, ""]:
    """DAMAGE with the published Gabler et al. 2019 coefficients (see :class:`DamageModel`).

    ``angular_accel_rad_s2`` [t, 3] in rad/s^2 is in SAE J211 head axes (x forward, y
    right, z down); z is negated before integrating, as the authors' reference
    implementation (UVA-CAB/DAMAGE v2.0) does, so the two agree on J211 data.
    """
    return DamageModel()(time_s, angular_accel_rad_s2)
