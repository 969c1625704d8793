"""The Hybrid III 50th neck as a 3-D joint at the occipital condyles (docs/model.md section 16).

The head turns relative to the neck's base (the carriage, in the head's mounted
orientation) by the relative rotation ``q_rel = q_base^-1 (x) q_head``. Its rotation
vector ``theta`` in the base's head axes (x forward, y left, z up) splits the bending:
``theta_x`` lateral bending, ``theta_y`` flexion (> 0, chin to chest) or extension
(< 0), ``theta_z`` axial torsion. Each component has its own law, the generalised
moment ``Q_i(theta_i, dtheta_i/dt)`` (the certified sagittal law and the planar
model's lateral law, helmetopt.models.neck; an ASSUMED torsion law), and the torque on
the head is ``tau = -J^T Q`` with ``dtheta/dt = J omega_rel``, ``J`` the derivative of
the log map along the quaternion kinematics (by autodiff). Then ``tau . omega_rel =
-Q . dtheta/dt`` exactly: the stored energy ``sum_i E_i(theta_i)`` and the laws'
dissipation close the energy balance, and the base takes ``-tau`` as a pure couple.

The OC is held by a translational spring-damper between the head's OC and a base-fixed
anchor, written in the base's axes: shear stiffness in x and y (the planar model's
value), an ASSUMED axial stiffness along z.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._validate import require_positive
from .fields import parameter
from .neck import HybridIIIHeadNeck, NeckBendingLaw, unloading_share
from .rigid_body import quaternion_rate_matrix, rotation_vector


class OccipitalJoint(eqx.Module):
    """Bending (lateral, sagittal, torsion) and translation at the OC.

    ``head_neck``: the certified sagittal law, the lateral law and the shear spring;
    ``torsion``: the axial-twist law (ASSUMED); ``axial_*``: the spring along the neck's
    axis [N/m, N s/m] (ASSUMED)."""

    head_neck: HybridIIIHeadNeck
    torsion: NeckBendingLaw
    axial_stiffness_N_m: Float[Array, ""] = parameter()
    axial_damping_N_s_m: Float[Array, ""] = parameter()

    def __check_init__(self):
        require_positive("neck axial stiffness [N/m]", self.axial_stiffness_N_m)

    def bending_rad(self, relative: Float[Array, " 4"]) -> Float[Array, " 3"]:
        """``theta``: (lateral, flexion, torsion) [rad] of the relative rotation."""
        return rotation_vector(relative)

    def bending_jacobian(self, relative: Float[Array, " 4"]) -> Float[Array, "3 3"]:
        """``J`` with ``dtheta/dt = J omega_rel`` (``omega_rel`` in head axes)."""
        return jax.jacfwd(rotation_vector)(relative) @ (0.5 * quaternion_rate_matrix(relative))

    def generalised_moments_N_m(self, angles_rad: Float[Array, " 3"], rates_rad_s: Float[Array, " 3"]):
        """``Q`` [N m] against each bending component."""
        neck = self.head_neck
        x, y, z = angles_rad
        vx, vy, vz = rates_rad_s
        return jnp.stack(
            [
                neck.lateral._moment_N_m(x, vx, unloading_share(x, vx)),
                neck.sagittal._moment_N_m(y, vy, unloading_share(y, vy)),
                self.torsion._moment_N_m(z, vz, unloading_share(z, vz)),
            ]
        )

    def bending_torque_N_m(
        self, relative: Float[Array, " 4"], relative_angular_velocity_rad_s: Float[Array, " 3"]
    ) -> tuple[Float[Array, " 3"], Float[Array, " 3"], Float[Array, " 3"]]:
        """Torque on the head in head axes [N m], and ``theta`` [rad] and its rate [rad/s]."""
        jacobian = self.bending_jacobian(relative)
        angles = self.bending_rad(relative)
        rates = jacobian @ relative_angular_velocity_rad_s
        return -jacobian.T @ self.generalised_moments_N_m(angles, rates), angles, rates

    def bending_energy_J(self, angles_rad: Float[Array, " 3"]) -> Float[Array, ""]:
        """Elastic energy [J] of the three bending laws."""
        neck = self.head_neck
        x, y, z = angles_rad
        return neck.lateral.elastic_energy_J(x) + neck.sagittal.elastic_energy_J(y) + self.torsion.elastic_energy_J(z)

    def bending_dissipation_W(self, angles_rad: Float[Array, " 3"], rates_rad_s: Float[Array, " 3"]):
        """Power [W] lost in the three bending laws (>= 0)."""
        neck = self.head_neck
        x, y, z = angles_rad
        vx, vy, vz = rates_rad_s
        return (
            neck.lateral.dissipation_power_W(x, vx)
            + neck.sagittal.dissipation_power_W(y, vy)
            + self.torsion.dissipation_power_W(z, vz)
        )

    @property
    def translational_stiffness_N_m(self) -> Float[Array, " 3"]:
        """Diagonal stiffness of the OC spring in base axes [N/m]: shear, shear, axial."""
        k = self.head_neck.shear_stiffness_N_m
        return jnp.stack([k, k, self.axial_stiffness_N_m])

    @property
    def translational_damping_N_s_m(self) -> Float[Array, " 3"]:
        """Diagonal damping of the OC spring in base axes [N s/m]."""
        c = self.head_neck.shear_damping_N_s_m
        return jnp.stack([c, c, self.axial_damping_N_s_m])

    def translational_force_N(self, deflection_m: Float[Array, " 3"], rate_m_s: Float[Array, " 3"]):
        """Force [N] of the OC spring in base axes, resisting the OC's deflection from its
        anchor (the head feels minus this)."""
        return self.translational_stiffness_N_m * deflection_m + self.translational_damping_N_s_m * rate_m_s
