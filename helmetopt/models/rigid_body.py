"""Rigid bodies in three dimensions with large rotations (docs/model.md section 16).

Orientation is a unit quaternion ``q = (w, x, y, z)`` that maps body coordinates to
world coordinates, ``p_world = R(q) p_body``; angular velocity ``omega`` is kept in the
body frame, where the inertia tensor is constant. The kinematics and Euler's equations::

    dq/dt = q (x) (0, omega) / 2          (quaternion product)
    I domega/dt = tau_body - omega x (I omega)

Every use of ``q`` normalises it first (:func:`rotation_matrix`), so the dynamics do not
depend on the norm's drift under integration; ``dq/dt`` above keeps the norm in exact
arithmetic. No Euler angles: no singular orientation.

A force between two bodies whose law is written in one body's frame (a liner element in
the shell's, the neck's spring in its base's) acts at the two bodies' own points, which
differ by the law's deflection ``d``; :func:`pair_couple_N_m` gives the couple that the
frame's body also takes, so that the pair exerts no net moment (angular momentum is
conserved) and the law's power equals the power the bodies receive (energy closes).
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError, require_positive
from .fields import parameter


def quaternion_product(a: Float[Array, " 4"], b: Float[Array, " 4"]) -> Float[Array, " 4"]:
    """Hamilton product ``a (x) b`` of quaternions ``(w, x, y, z)``."""
    aw, av = a[0], a[1:]
    bw, bv = b[0], b[1:]
    return jnp.concatenate([(aw * bw - av @ bv)[None], aw * bv + bw * av + jnp.cross(av, bv)])


def quaternion_conjugate(q: Float[Array, " 4"]) -> Float[Array, " 4"]:
    """``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion."""
    return q * jnp.asarray([1.0, -1.0, -1.0, -1.0])


def normalised(q: Float[Array, " 4"]) -> Float[Array, " 4"]:
    """``q / |q|``: the renormalisation every use of an integrated quaternion goes through."""
    return q / jnp.sqrt(q @ q)


def rotation_matrix(q: Float[Array, " 4"]) -> Float[Array, "3 3"]:
    """``R(q / |q|)``: body-to-world rotation matrix."""
    w, x, y, z = normalised(q)
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(matrix: ArrayLike) -> Float[Array, " 4"]:
    """Unit quaternion (``w >= 0``) of a rotation matrix (Shepperd's method, NumPy-side
    data such as a test's initial orientation)."""
    m = jnp.asarray(matrix, dtype=float)
    trace = jnp.trace(m)
    candidates = jnp.stack(
        [
            jnp.stack([1 + trace, m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]),
            jnp.stack([m[2, 1] - m[1, 2], 1 + 2 * m[0, 0] - trace, m[0, 1] + m[1, 0], m[0, 2] + m[2, 0]]),
            jnp.stack([m[0, 2] - m[2, 0], m[0, 1] + m[1, 0], 1 + 2 * m[1, 1] - trace, m[1, 2] + m[2, 1]]),
            jnp.stack([m[1, 0] - m[0, 1], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], 1 + 2 * m[2, 2] - trace]),
        ]
    )
    pivot = jnp.argmax(jnp.stack([trace, m[0, 0], m[1, 1], m[2, 2]]))
    q = candidates[pivot]
    q = q / jnp.sqrt(q @ q)
    return jnp.where(q[0] < 0, -q, q)


def rotation_vector(q: Float[Array, " 4"]) -> Float[Array, " 3"]:
    """Rotation vector (axis times angle [rad], ``|angle| <= pi``) of ``q``: the log map,
    smooth through the identity (series below 1e-6 rad of sine), differentiable."""
    q = normalised(q)
    q = jnp.where(q[0] < 0, -q, q)
    w, v = q[0], q[1:]
    s2 = v @ v
    small = s2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    factor = jnp.where(small, 2.0 / w * (1.0 - s2 / (3.0 * w * w)), 2.0 * jnp.arctan2(s, w) / s)
    return factor * v


def quaternion_rate_matrix(q: Float[Array, " 4"]) -> Float[Array, "4 3"]:
    """``G(q)`` with ``dq/dt = G(q) omega / 2`` for body-frame ``omega``."""
    w, x, y, z = q
    return jnp.array([[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]])


class RotationState(eqx.Module):
    """Orientation (quaternion, body to world) and body-frame angular velocity [rad/s]."""

    orientation: Float[Array, " 4"]
    angular_velocity_rad_s: Float[Array, " 3"]


class TranslationState(eqx.Module):
    """Position [m] and velocity [m/s] of a point mass or a body's CG, world frame."""

    position_m: Float[Array, " 3"]
    velocity_m_s: Float[Array, " 3"]


class RigidBodyState(eqx.Module):
    """A rigid body's CG translation and its rotation."""

    translation: TranslationState
    rotation: RotationState


def solve_3x3(matrix: Float[Array, "3 3"], rhs: Float[Array, " 3"]) -> Float[Array, " 3"]:
    """``matrix^-1 rhs`` by the adjugate (Cramer's rule): with rows ``a0, a1, a2`` the
    inverse's columns are ``a1 x a2, a2 x a0, a0 x a1`` over ``det = a0 . (a1 x a2)``.

    Elementwise arithmetic, so that a vmapped batch of solves fuses with the laws around
    it; ``jnp.linalg.solve`` makes each a LAPACK call (an LU and two triangular solves
    per matrix), which took about a fifth of the vmapped 3-D right-hand side's time on
    the CPU (``benchmarks/bench_inertia_solve.py``). Its relative error is of the order
    of the condition number times the float64 epsilon: ~1e-15 for an inertia tensor
    (condition number under ~10 for a head, shell or carriage), tested against LU."""
    a0, a1, a2 = matrix[0], matrix[1], matrix[2]
    c0, c1, c2 = jnp.cross(a1, a2), jnp.cross(a2, a0), jnp.cross(a0, a1)
    return (c0 * rhs[0] + c1 * rhs[1] + c2 * rhs[2]) / (a0 @ c0)


def rotation_rate(
    inertia_kg_m2: Float[Array, "3 3"], rotation: RotationState, torque_body_N_m: Float[Array, " 3"]
) -> RotationState:
    """Time derivative of a rotation under a body-frame torque [N m] (Euler's equations)."""
    omega = rotation.angular_velocity_rad_s
    gyroscopic = jnp.cross(omega, inertia_kg_m2 @ omega)
    return RotationState(
        orientation=0.5 * quaternion_rate_matrix(rotation.orientation) @ omega,
        angular_velocity_rad_s=solve_3x3(inertia_kg_m2, torque_body_N_m - gyroscopic),
    )


def translation_rate(
    mass_kg: Float[Array, ""], translation: TranslationState, force_N: Float[Array, " 3"]
) -> TranslationState:
    """Time derivative of a translation under a world-frame force [N]."""
    return TranslationState(position_m=translation.velocity_m_s, velocity_m_s=force_N / mass_kg)


def pair_couple_N_m(deflection_m: Float[Array, " 3"], force_on_first_N: Float[Array, " 3"]) -> Float[Array, " 3"]:
    """World couple [N m] on the body whose frame holds a two-point law, when the law
    pushes the first body with ``force_on_first_N`` at its point and the second with the
    opposite at its own, ``deflection_m`` = first point minus second (world): ``-d x F``.
    With it the pair's moment about any point vanishes, and the power the two bodies
    receive is minus the law's ``f . dd/dt`` with ``dd/dt`` taken in that frame."""
    return -jnp.cross(deflection_m, force_on_first_N)


class RigidBody(eqx.Module):
    """Mass [kg] and inertia tensor about the CG in body axes [kg m^2] (symmetric,
    positive definite)."""

    mass_kg: Float[Array, ""] = parameter()
    inertia_kg_m2: Float[Array, "3 3"] = parameter()

    def __check_init__(self):
        require_positive("rigid-body mass [kg]", self.mass_kg)
        if jnp.shape(self.inertia_kg_m2)[-2:] != (3, 3):
            raise InputError(f"inertia tensor must be 3 x 3 [kg m^2], got shape {list(jnp.shape(self.inertia_kg_m2))}")

    def rate(
        self, state: RigidBodyState, force_N: Float[Array, " 3"], torque_world_N_m: Float[Array, " 3"]
    ) -> RigidBodyState:
        """Time derivative under a world force [N] at the CG and a world torque [N m]."""
        torque_body = rotation_matrix(state.rotation.orientation).T @ torque_world_N_m
        return RigidBodyState(
            translation=translation_rate(self.mass_kg, state.translation, force_N),
            rotation=rotation_rate(self.inertia_kg_m2, state.rotation, torque_body),
        )

    def kinetic_energy_J(self, state: RigidBodyState) -> Float[Array, ""]:
        v = state.translation.velocity_m_s
        return 0.5 * self.mass_kg * v @ v + rotational_energy_J(self.inertia_kg_m2, state.rotation)

    def momentum_kg_m_s(self, state: RigidBodyState) -> Float[Array, " 3"]:
        return self.mass_kg * state.translation.velocity_m_s

    def angular_momentum_kg_m2_s(self, state: RigidBodyState) -> Float[Array, " 3"]:
        """About the world origin [kg m^2/s]."""
        t = state.translation
        return self.mass_kg * jnp.cross(t.position_m, t.velocity_m_s) + spin_momentum(
            self.inertia_kg_m2, state.rotation
        )


def rotational_energy_J(inertia_kg_m2: Float[Array, "3 3"], rotation: RotationState) -> Float[Array, ""]:
    """``omega . I omega / 2`` [J]."""
    omega = rotation.angular_velocity_rad_s
    return 0.5 * omega @ inertia_kg_m2 @ omega


def spin_momentum(inertia_kg_m2: Float[Array, "3 3"], rotation: RotationState) -> Float[Array, " 3"]:
    """World-frame angular momentum about the CG, ``R I omega`` [kg m^2/s]."""
    return rotation_matrix(rotation.orientation) @ inertia_kg_m2 @ rotation.angular_velocity_rad_s


def world_point_m(
    translation: TranslationState, matrix: Float[Array, "3 3"], point_body_m: Float[Array, " 3"]
) -> Float[Array, " 3"]:
    """World position [m] of a body-fixed point given in body axes from the reference,
    the body's rotation matrix ``matrix`` (body to world) already at hand."""
    return translation.position_m + matrix @ point_body_m


def world_point_velocity_m_s(
    translation: TranslationState,
    matrix: Float[Array, "3 3"],
    angular_velocity_rad_s: Float[Array, " 3"],
    point_body_m: Float[Array, " 3"],
) -> Float[Array, " 3"]:
    """World velocity [m/s] of that point, ``v + R (omega x r)``, with ``omega`` in body
    axes and ``R`` = ``matrix`` already at hand."""
    return translation.velocity_m_s + matrix @ jnp.cross(angular_velocity_rad_s, point_body_m)


def point_position_m(
    translation: TranslationState, rotation: RotationState, point_body_m: Float[Array, " 3"]
) -> Float[Array, " 3"]:
    """World position [m] of a body-fixed point given in body axes from the reference."""
    return world_point_m(translation, rotation_matrix(rotation.orientation), point_body_m)


def point_velocity_m_s(
    translation: TranslationState, rotation: RotationState, point_body_m: Float[Array, " 3"]
) -> Float[Array, " 3"]:
    """World velocity [m/s] of that point: ``v + R (omega x r)``."""
    return world_point_velocity_m_s(
        translation, rotation_matrix(rotation.orientation), rotation.angular_velocity_rad_s, point_body_m
    )


def at_rest(position_m: ArrayLike = (0.0, 0.0, 0.0), orientation: ArrayLike = (1.0, 0.0, 0.0, 0.0)) -> RigidBodyState:
    """A body at rest at this position [m] and orientation (quaternion)."""
    zero = jnp.zeros(3)
    return RigidBodyState(
        TranslationState(jnp.asarray(position_m, dtype=float), zero),
        RotationState(jnp.asarray(orientation, dtype=float), zero),
    )
