"""The neck certification test (49 CFR 572.33) on the 3-D OC joint (docs/model.md section 16.2).

The planar test of :mod:`helmetopt.scenarios.neck_pendulum` with the 3-D bodies: the
head a rigid body (the 3-D impactor's inertia tensor, the Hybrid III mass) on the
:class:`~helmetopt.models.neck3d.OccipitalJoint`, whose base is the pendulum. In the
pendulum's (translating, non-rotating) frame the head feels ``m A(t)`` along the travel
at its CG: forward (+x, head axes) when the face leads (flexion), rearward when the back
of the head leads (extension). The OC is held by the joint's 3-D spring (shear along x
and y, axial along z, where the planar test holds it rigidly). The reported rotation is
the flexion component of the relative rotation vector, signed in the test's own
direction, and the OC moment its generalised moment.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import ArrayLike, Float

from .._validate import require_choice
from ..models.neck3d import OccipitalJoint
from ..models.rigid_body import (
    RigidBody,
    RigidBodyState,
    at_rest,
    point_position_m,
    point_velocity_m_s,
    rotation_matrix,
)
from .neck_pendulum import (
    MODES,
    PendulumResponse,
    PendulumTest,
    corridor_measurements,
    pulse_inside_corridor,
    solve_pendulum,
)


def simulate_pendulum3d(
    joint: OccipitalJoint, inertia_kg_m2: Float[ArrayLike, "3 3"], test: PendulumTest
) -> PendulumResponse:
    """Integrate the test (Tsit5, rtol 1e-8) and sample every 0.1 ms. Both modes run
    one compiled program: the mode's direction and pulse enter as arrays."""
    require_choice("neck-certification mode", test.mode, MODES)
    lead = jnp.asarray({"flexion": 1.0, "extension": -1.0}[test.mode])
    knots = (jnp.asarray(test.pulse_time_s), jnp.asarray(test.pulse_m_s2))
    return _simulate(joint, jnp.asarray(inertia_kg_m2, dtype=float), lead, knots)


@eqx.filter_jit
def _simulate(joint: OccipitalJoint, inertia_kg_m2, lead, knots) -> PendulumResponse:
    knot_time_s, knot_m_s2 = knots
    hn = joint.head_neck
    head = RigidBody(hn.head_mass_kg, inertia_kg_m2)
    oc = jnp.stack([-hn.oc_behind_cg_m, 0.0, -hn.oc_below_cg_m])
    travel = jnp.stack([lead, 0.0, 0.0])

    def loads(y: RigidBodyState):
        rot = rotation_matrix(y.rotation.orientation)
        deflection = point_position_m(y.translation, y.rotation, oc) - oc
        rate = point_velocity_m_s(y.translation, y.rotation, oc)
        spring = -joint.translational_force_N(deflection, rate)
        torque, angles, rates = joint.bending_torque_N_m(y.rotation.orientation, y.rotation.angular_velocity_rad_s)
        return spring, torque, angles, rates, rot

    def field(t, y, args):
        spring, torque, _, _, rot = loads(y)
        inertial = head.mass_kg * jnp.interp(t, knot_time_s, knot_m_s2, right=0.0) * travel
        return head.rate(y, spring + inertial, jnp.cross(rot @ oc, spring) + rot @ torque)

    times, solution = solve_pendulum(field, at_rest(), knot_time_s)

    def observe(y):
        spring, _, angles, rates, _ = loads(y)
        moment = joint.generalised_moments_N_m(angles, rates)[1]
        return lead * angles[1], lead * moment, -lead * spring[0]

    rotation, moment, shear = jax.vmap(observe)(solution.ys)
    return PendulumResponse.from_solve(times, rotation, moment, shear, hn.load_cell_to_oc_m, solution)


def certification_report3d(joint: OccipitalJoint, inertia_kg_m2, test: PendulumTest) -> dict:
    """Simulate ``test`` on the 3-D joint; each corridor quantity with its bounds."""
    response = simulate_pendulum3d(joint, inertia_kg_m2, test)
    measured, checks = corridor_measurements(test, response)
    inside = all(checks.values()) and pulse_inside_corridor(test) and bool(response.succeeded)
    return {"mode": test.mode, "measured": measured, "checks": checks, "inside_corridor": bool(inside)}
