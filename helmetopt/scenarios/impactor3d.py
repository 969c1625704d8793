"""The NFL linear impactor in three dimensions (docs/model.md section 16).

Bodies (world frame: the rig's, ``x`` along the ram's travel and the table; the head's
own axes x forward, y left, z up):

- the ram, a point mass on its line ``u`` (its rail takes every other load);
- the helmet shell, a rigid body (:class:`~helmetopt.models.rigid_body.RigidBody`);
- the head: THIM's skull and brain masses, each translating in 3-D, and the head's
  rotation (orientation, body-frame angular velocity, the head's inertia tensor about
  its CG). Points struck through the liner or the facemask ride on the skull
  (``x_s + R r``), the occipital condyles on the brain, the head's bulk
  (``x_b + R r_oc``), the planar model's split in 3-D. THIM's coupling (k1, c1, c2) acts
  on the brain's offset from the skull in head axes, the same in every direction
  (its 3-D generalisation, ASSUMED isotropic);
- the carriage, a rigid body that slides along ``u`` on the table (the rail holds the
  rest; every direction free in a free-flight check).

Joints and contacts: the ram's cap and the shell meet through the ram-cap law on a
shell-fixed contact sphere tangent to the ram face at the struck point (the contact
follows the shell as it turns); the facemask path is the same law from the ram face to a
head-fixed sphere; the liner's elements join head and shell
(:class:`~helmetopt.models.liner.LinerElements`); the neck
(:class:`~helmetopt.models.neck3d.OccipitalJoint`) joins the head at the OC to the
carriage. Every two-point law is written in one body's axes and that body takes the
pair's couple (:func:`~helmetopt.models.rigid_body.pair_couple_N_m`), so linear and
angular momentum are conserved by the internal forces and the laws' powers close the
energy balance. Gravity is left out, as in the planar model.

The model meets the solver contract's adaptive part (``vector_field`` and
``energy_accumulators``; its ``contact_*`` methods give the ram cap's, the facemask's
and every liner element's stroke, rate and normal force for observation): it is
integrated by :class:`~helmetopt.solvers.Tsit5Solver`, not by the fixed-step solver,
whose matrices assume dynamics linear in the state.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..models.fields import parameter
from ..models.head import THIM
from ..models.liner import LinerElements
from ..models.lossy_spring import LossySpring
from ..models.neck3d import OccipitalJoint
from ..models.rigid_body import (
    RigidBody,
    RigidBodyState,
    RotationState,
    TranslationState,
    at_rest,
    pair_couple_N_m,
    quaternion_conjugate,
    quaternion_product,
    rotation_matrix,
    rotation_rate,
    rotational_energy_J,
    spin_momentum,
    translation_rate,
    world_point_m,
    world_point_velocity_m_s,
)


class Impactor3DState(eqx.Module):
    """ODE state: the ram along its line [m, m/s], THIM's skull and brain, THIM's
    Maxwell node (offset from the skull in head axes [m]), the head's rotation, the
    shell and the carriage, and running energies [J]."""

    ram_position_m: Float[Array, ""]
    ram_velocity_m_s: Float[Array, ""]
    skull: TranslationState
    brain: TranslationState
    maxwell_node_m: Float[Array, " 3"]
    head_rotation: RotationState
    shell: RigidBodyState
    carriage: RigidBodyState
    contact_work_J: Float[Array, ""]
    neck_dissipated_J: Float[Array, ""]
    brain_dissipated_J: Float[Array, ""]


class BodyRotations(eqx.Module):
    """The rotation matrices (body to world) of one state's head, shell, carriage and
    neck base, and the base's orientation: each computed once per evaluation of the laws
    and handed to every law that needs it (the 3-D model's laws read each 3 to 6 times;
    computed per use, they were 40 % of its traced program)."""

    head: Float[Array, "3 3"]
    shell: Float[Array, "3 3"]
    carriage: Float[Array, "3 3"]
    base: Float[Array, "3 3"]
    base_orientation: Float[Array, " 4"]


class ImpactGeometry(eqx.Module):
    """Where and how the ram strikes: its travel ``direction`` in head axes (unit), the
    struck point on the shell's outer surface [m] from the head CG (head axes), the
    contact sphere's radius [m] and the head's mounted orientation (quaternion, head
    axes to world, mapping ``direction`` to world x)."""

    direction: Float[Array, " 3"] = parameter()
    strike_point_m: Float[Array, " 3"] = parameter()
    contact_radius_m: Float[Array, ""] = parameter()
    mount_orientation: Float[Array, " 4"] = parameter()


class Impactor3D(eqx.Module):
    """One impact in 3-D (module docstring). ``head`` gives THIM's masses and coupling,
    ``head_inertia_kg_m2`` the head's inertia tensor about its CG (head axes);
    ``oc_point_m`` the OC from the head CG (head axes); ``shell_cg_m`` the shell's CG
    from the head CG at fit (head axes; the shell's axes are the head's at fit);
    ``carriage_free_translation`` (3, world) and ``carriage_free_rotation`` (0 or 1)
    say which of the carriage's motions its rail allows."""

    ram_mass_kg: Float[Array, ""] = parameter()
    head: THIM
    head_inertia_kg_m2: Float[Array, "3 3"] = parameter()
    oc_point_m: Float[Array, " 3"] = parameter()
    neck: OccipitalJoint
    shell: RigidBody
    shell_cg_m: Float[Array, " 3"] = parameter()
    liner: LinerElements
    carriage: RigidBody
    ram_cap: LossySpring
    facemask: LossySpring
    facemask_fraction: Float[Array, ""] = parameter()
    geometry: ImpactGeometry
    carriage_free_translation: Float[Array, " 3"] = parameter()
    carriage_free_rotation: Float[Array, ""] = parameter()

    # --- geometry at fit (head axes) -------------------------------------------------
    @property
    def _ram_axis(self) -> Float[Array, " 3"]:
        return jnp.asarray([1.0, 0.0, 0.0])

    def _shell_contact_centre_body_m(self):
        g = self.geometry
        return g.strike_point_m + g.contact_radius_m * g.direction - self.shell_cg_m

    def _head_contact_centre_body_m(self):
        g = self.geometry
        return g.strike_point_m + g.contact_radius_m * g.direction

    def initial_state(self, speed_m_s: ArrayLike, ram_gap_m: ArrayLike = 0.0) -> Impactor3DState:
        """At rest at first contact, the ram at ``speed_m_s`` [m/s] along world x,
        ``ram_gap_m`` [m] short of the shell (0: touching)."""
        speed = jnp.asarray(speed_m_s, dtype=float)
        q0 = self.geometry.mount_orientation
        r0 = rotation_matrix(q0)
        zero3, zero = jnp.zeros(3), jnp.zeros_like(speed)
        return Impactor3DState(
            ram_position_m=zero - jnp.asarray(ram_gap_m, dtype=float),
            ram_velocity_m_s=speed,
            skull=TranslationState(zero3, zero3),
            brain=TranslationState(zero3, zero3),
            maxwell_node_m=zero3,
            head_rotation=RotationState(q0, zero3),
            shell=at_rest(r0 @ self.shell_cg_m, q0),
            carriage=at_rest(r0 @ self.oc_point_m),
            contact_work_J=zero,
            neck_dissipated_J=zero,
            brain_dissipated_J=zero,
        )

    # --- the laws --------------------------------------------------------------------
    def _rotations(self, y: Impactor3DState) -> BodyRotations:
        """The rotation matrices of ``y``'s bodies, for the laws of one evaluation."""
        base = self._base_orientation(y)
        return BodyRotations(
            head=rotation_matrix(y.head_rotation.orientation),
            shell=rotation_matrix(y.shell.rotation.orientation),
            carriage=rotation_matrix(y.carriage.rotation.orientation),
            base=rotation_matrix(base),
            base_orientation=base,
        )

    def _ram_contacts(self, y: Impactor3DState, rotations: BodyRotations | None = None):
        """Strokes [m], rates [m/s] of the ram cap (ram face vs shell sphere) and the
        facemask path (ram face vs head sphere); ``rotations``: :meth:`_rotations` of
        ``y``, if the caller has them."""
        r = self._rotations(y) if rotations is None else rotations
        u = self._ram_axis
        g = self.geometry
        face = u @ (rotation_matrix(g.mount_orientation) @ g.strike_point_m) + y.ram_position_m
        shell_point, head_point = self._shell_contact_centre_body_m(), self._head_contact_centre_body_m()
        shell_omega, head_omega = y.shell.rotation.angular_velocity_rad_s, y.head_rotation.angular_velocity_rad_s
        shell_centre = world_point_m(y.shell.translation, r.shell, shell_point)
        shell_rate = world_point_velocity_m_s(y.shell.translation, r.shell, shell_omega, shell_point)
        head_centre = world_point_m(y.skull, r.head, head_point)
        head_rate = world_point_velocity_m_s(y.skull, r.head, head_omega, head_point)
        rho = g.contact_radius_m
        strokes = jnp.stack([face - (u @ shell_centre - rho), face - (u @ head_centre - rho)])
        rates = jnp.stack([y.ram_velocity_m_s - u @ shell_rate, y.ram_velocity_m_s - u @ head_rate])
        return strokes, rates

    def _liner_kinematics(self, y: Impactor3DState, rotations: BodyRotations | None = None):
        """Per element, in shell axes: the head point from the head CG, the head point
        from the shell CG, the deflection ``d`` (head point minus shell point) and its
        rate in the shell's frame (``rotations`` as :meth:`_ram_contacts`).

        Written in shell axes once per evaluation, not per element in world axes: with
        ``Q = R_s^T R_h`` (head axes to shell axes), ``d_k = R_s^T (x_skull - x_shell) +
        Q r_k - r'_k`` and ``dd_k/dt = R_s^T (v_skull - v_shell) + (Q w_h) x (Q r_k) -
        w_s x (r'_k + d_k)``, one product with ``Q`` an element (``r_k`` the head
        point from the head CG, ``r'_k = r_k - c`` the shell point from the shell's CG
        ``c``, ``w`` the body-axes angular velocities)."""
        r = self._rotations(y) if rotations is None else rotations
        to_shell = r.shell.T
        head_to_shell = to_shell @ r.head
        shell_omega = y.shell.rotation.angular_velocity_rad_s
        head_omega = head_to_shell @ y.head_rotation.angular_velocity_rad_s
        offset = to_shell @ (y.skull.position_m - y.shell.translation.position_m)
        offset_rate = to_shell @ (y.skull.velocity_m_s - y.shell.translation.velocity_m_s)
        head_points = self.liner.head_points_m @ head_to_shell.T
        from_shell_cg = offset + head_points
        deflection = from_shell_cg - (self.liner.head_points_m - self.shell_cg_m)
        rate = offset_rate + jnp.cross(head_omega, head_points) - jnp.cross(shell_omega, from_shell_cg)
        return head_points, from_shell_cg, deflection, rate

    def _thim(self, y: Impactor3DState, rotations: BodyRotations | None = None):
        """Brain offset (world), its head-axes offset and rate, and the coupling's force
        on the brain in head axes (``rotations`` as :meth:`_ram_contacts`)."""
        rot_h = rotation_matrix(y.head_rotation.orientation) if rotations is None else rotations.head
        offset_world = y.brain.position_m - y.skull.position_m
        offset = rot_h.T @ offset_world
        rate = rot_h.T @ (y.brain.velocity_m_s - y.skull.velocity_m_s) - jnp.cross(
            y.head_rotation.angular_velocity_rad_s, offset
        )
        force = -self.head.k1_N_m * y.maxwell_node_m - self.head.c2_N_s_m * rate
        return offset_world, offset, rate, force

    def _base_orientation(self, y: Impactor3DState):
        return quaternion_product(y.carriage.rotation.orientation, self.geometry.mount_orientation)

    def _neck(self, y: Impactor3DState, rotations: BodyRotations | None = None):
        """The OC spring's deflection (world), its base-axes deflection and rate; the
        relative rotation and its head-axes angular velocity (``rotations`` as
        :meth:`_ram_contacts`)."""
        r = self._rotations(y) if rotations is None else rotations
        q_base, rot_b = r.base_orientation, r.base
        p_oc = world_point_m(y.brain, r.head, self.oc_point_m)
        v_oc = world_point_velocity_m_s(y.brain, r.head, y.head_rotation.angular_velocity_rad_s, self.oc_point_m)
        anchor, anchor_rate = y.carriage.translation.position_m, y.carriage.translation.velocity_m_s
        d_world = p_oc - anchor
        omega_c_world = r.carriage @ y.carriage.rotation.angular_velocity_rad_s
        rate = rot_b.T @ (v_oc - anchor_rate - jnp.cross(omega_c_world, d_world))
        relative = quaternion_product(quaternion_conjugate(q_base), y.head_rotation.orientation)
        omega_base_in_head = rotation_matrix(relative).T @ (rot_b.T @ omega_c_world)
        omega_rel = y.head_rotation.angular_velocity_rad_s - omega_base_in_head
        return d_world, rot_b.T @ d_world, rate, relative, omega_rel, rot_b

    def _loads(self, y: Impactor3DState) -> dict:
        """Every force and torque on every body, and every power (one pass)."""
        u = self._ram_axis
        f = self.facemask_fraction
        rotations = self._rotations(y)
        rot_h, rot_s = rotations.head, rotations.shell

        # Ram cap and facemask path, along the ram's line.
        strokes, rates = self._ram_contacts(y, rotations)
        cap = (1.0 - f) * self.ram_cap.force_N(strokes[0], rates[0])
        mask = f * self.facemask.force_N(strokes[1], rates[1])
        ram_force = -(cap + mask)
        shell_force = cap * u
        shell_torque = jnp.cross(rot_s @ self._shell_contact_centre_body_m(), cap * u)
        skull_force = mask * u
        head_torque = jnp.cross(rot_h @ self._head_contact_centre_body_m(), mask * u)
        contact_power = cap * rates[0] + mask * rates[1]

        # Liner: the sums in shell axes, then rotated once. Each element pushes the head
        # at its head point and the shell at its shell point; the shell, whose axes hold
        # the law, also takes the pair's couple -d x f (pair_couple_N_m), so about the
        # shell's CG its moment is -(r' + d) x f.
        head_points, from_shell_cg, d_shell, d_rate = self._liner_kinematics(y, rotations)
        f_shell_axes, liner_power, liner_strokes, liner_normal = self.liner.forces(d_shell, d_rate)
        liner_force = rot_s @ jnp.sum(f_shell_axes, axis=0)
        skull_force = skull_force + liner_force
        head_torque = head_torque + rot_s @ jnp.sum(jnp.cross(head_points, f_shell_axes), axis=0)
        shell_force = shell_force - liner_force
        shell_torque = shell_torque - rot_s @ jnp.sum(jnp.cross(from_shell_cg, f_shell_axes), axis=0)
        contact_power = contact_power + jnp.sum(liner_power)

        # THIM between skull and brain (law in head axes: the head takes the couple).
        offset_world, _, thim_rate, thim_force = self._thim(y, rotations)
        brain_force_world = rot_h @ thim_force
        skull_force = skull_force - brain_force_world
        head_torque = head_torque + pair_couple_N_m(offset_world, brain_force_world)
        head = self.head
        brain_power = head.k1_N_m**2 * (y.maxwell_node_m @ y.maxwell_node_m) / head.c1_N_s_m + head.c2_N_s_m * (
            thim_rate @ thim_rate
        )
        node_rate = thim_rate - (head.k1_N_m / head.c1_N_s_m) * y.maxwell_node_m

        # Neck: OC spring (law in base axes: the carriage takes the couple) and bending.
        n_world, n_base, n_rate, relative, omega_rel, rot_b = self._neck(y, rotations)
        neck_force = -(rot_b @ self.neck.translational_force_N(n_base, n_rate))
        bending_torque, angles, angle_rates = self.neck.bending_torque_N_m(relative, omega_rel)
        bending_world = rot_h @ bending_torque
        head_torque = head_torque + jnp.cross(rot_h @ self.oc_point_m, neck_force) + bending_world
        carriage_force = -neck_force
        carriage_torque = pair_couple_N_m(n_world, neck_force) - bending_world
        neck_power = n_rate @ (self.neck.translational_damping_N_s_m * n_rate) + self.neck.bending_dissipation_W(
            angles, angle_rates
        )
        return {
            "ram_force_N": ram_force,
            "skull_force_N": skull_force,
            "brain_force_N": brain_force_world + neck_force,
            "head_torque_N_m": head_torque,
            "shell_force_N": shell_force,
            "shell_torque_N_m": shell_torque,
            "carriage_force_N": carriage_force,
            "carriage_torque_N_m": carriage_torque,
            "node_rate_m_s": node_rate,
            "contact_power_W": contact_power,
            "neck_power_W": neck_power,
            "brain_power_W": brain_power,
            "cap_force_N": cap,
            "mask_force_N": mask,
            "liner_strokes_m": liner_strokes,
            "liner_normal_N": liner_normal,
            "neck_angles_rad": angles,
        }

    def rate(self, y: Impactor3DState, loads: dict) -> Impactor3DState:
        """Time derivative under the loads of :meth:`_loads`."""
        head = self.head
        rot_h = rotation_matrix(y.head_rotation.orientation)
        carriage = self.carriage.rate(y.carriage, loads["carriage_force_N"], loads["carriage_torque_N_m"])
        carriage = RigidBodyState(
            TranslationState(
                carriage.translation.position_m, self.carriage_free_translation * carriage.translation.velocity_m_s
            ),
            RotationState(
                carriage.rotation.orientation, self.carriage_free_rotation * carriage.rotation.angular_velocity_rad_s
            ),
        )
        return Impactor3DState(
            ram_position_m=y.ram_velocity_m_s,
            ram_velocity_m_s=loads["ram_force_N"] / self.ram_mass_kg,
            skull=translation_rate(head.skull_mass_kg, y.skull, loads["skull_force_N"]),
            brain=translation_rate(head.brain_mass_kg, y.brain, loads["brain_force_N"]),
            maxwell_node_m=loads["node_rate_m_s"],
            head_rotation=rotation_rate(self.head_inertia_kg_m2, y.head_rotation, rot_h.T @ loads["head_torque_N_m"]),
            shell=self.shell.rate(y.shell, loads["shell_force_N"], loads["shell_torque_N_m"]),
            carriage=carriage,
            contact_work_J=loads["contact_power_W"],
            neck_dissipated_J=loads["neck_power_W"],
            brain_dissipated_J=loads["brain_power_W"],
        )

    def vector_field(self, t, y: Impactor3DState, args) -> Impactor3DState:
        """Time derivative of the state."""
        return self.rate(y, self._loads(y))

    def energy_accumulators(self, y: Impactor3DState) -> tuple:
        return y.contact_work_J, y.neck_dissipated_J, y.brain_dissipated_J

    # --- the solver contract's observation part ----------------------------------------
    def contact_strokes_m(self, y: Impactor3DState) -> Float[Array, " k"]:
        """Ram cap, facemask path, then every liner element's stroke [m]."""
        strokes, _ = self._ram_contacts(y)
        _, _, d_shell, _ = self._liner_kinematics(y)
        return jnp.concatenate([strokes, jnp.sum(self.liner.normals * d_shell, axis=-1)])

    def contact_rates_m_s(self, y: Impactor3DState) -> Float[Array, " k"]:
        """Rates [m/s] of :meth:`contact_strokes_m`."""
        _, rates = self._ram_contacts(y)
        _, _, _, d_rate = self._liner_kinematics(y)
        return jnp.concatenate([rates, jnp.sum(self.liner.normals * d_rate, axis=-1)])

    def contact_forces_N(self, strokes_m: Float[Array, " k"], rates_m_s: Float[Array, " k"]) -> Float[Array, " k"]:
        """Normal forces [N] of :meth:`contact_strokes_m`'s contacts, each of its own
        stroke and rate (the liner's shear is not among them)."""
        f = self.facemask_fraction
        cap = (1.0 - f) * self.ram_cap.force_N(strokes_m[0], rates_m_s[0])
        mask = f * self.facemask.force_N(strokes_m[1], rates_m_s[1])
        # Along each element's axis only: the normal law reads the stroke alone.
        deflection = strokes_m[2:, None] * self.liner.normals
        rate = rates_m_s[2:, None] * self.liner.normals
        _, _, _, normal = self.liner.forces(deflection, rate)
        return jnp.concatenate([jnp.stack([cap, mask]), normal])

    # --- outputs ---------------------------------------------------------------------
    def head_kinematics_head_axes(self, y: Impactor3DState):
        """Head-CG linear acceleration [m/s^2], angular velocity [rad/s] and angular
        acceleration [rad/s^2], in head axes (x forward, y left, z up)."""
        return self.head_kinematics_from_rate(y, self.vector_field(0.0, y, None))

    def head_kinematics_from_rate(self, y: Impactor3DState, rate: Impactor3DState):
        """:meth:`head_kinematics_head_axes` from the state and its time derivative
        ``rate`` (:meth:`vector_field`): the head CG's acceleration is THIM's masses'
        ``(m_s a_s + m_b a_b) / M``, the angular acceleration the rate of ``omega``."""
        head = self.head
        rot_h = rotation_matrix(y.head_rotation.orientation)
        momentum_rate = head.skull_mass_kg * rate.skull.velocity_m_s + head.brain_mass_kg * rate.brain.velocity_m_s
        accel = momentum_rate / head.total_mass_kg
        return rot_h.T @ accel, y.head_rotation.angular_velocity_rad_s, rate.head_rotation.angular_velocity_rad_s

    # --- conserved quantities ----------------------------------------------------------
    def _translations(self, y: Impactor3DState):
        head = self.head
        return (
            (head.skull_mass_kg, y.skull),
            (head.brain_mass_kg, y.brain),
            (self.shell.mass_kg, y.shell.translation),
            (self.carriage.mass_kg, y.carriage.translation),
        )

    def momentum_kg_m_s(self, y: Impactor3DState) -> Float[Array, " 3"]:
        """Linear momentum [kg m/s], the ram's along its line included."""
        total = sum(m * t.velocity_m_s for m, t in self._translations(y))
        return total + self.ram_mass_kg * y.ram_velocity_m_s * self._ram_axis

    def angular_momentum_kg_m2_s(self, y: Impactor3DState) -> Float[Array, " 3"]:
        """Angular momentum about the world origin [kg m^2/s], without the ram (on its
        rail, the ram takes moments from the rail, which a free-flight check leaves out
        by keeping it clear of the shell)."""
        total = sum(m * jnp.cross(t.position_m, t.velocity_m_s) for m, t in self._translations(y))
        return (
            total
            + spin_momentum(self.head_inertia_kg_m2, y.head_rotation)
            + spin_momentum(self.shell.inertia_kg_m2, y.shell.rotation)
            + spin_momentum(self.carriage.inertia_kg_m2, y.carriage.rotation)
        )

    def mechanical_energy_J(self, y: Impactor3DState) -> Float[Array, ""]:
        """Kinetic energy of every body plus the energy stored in THIM's spring and the
        neck [J]. With the contact work and the neck's and brain's dissipation it stays
        at its initial value."""
        kinetic = sum(0.5 * m * t.velocity_m_s @ t.velocity_m_s for m, t in self._translations(y))
        kinetic = kinetic + 0.5 * self.ram_mass_kg * y.ram_velocity_m_s**2
        kinetic = kinetic + rotational_energy_J(self.head_inertia_kg_m2, y.head_rotation)
        kinetic = kinetic + rotational_energy_J(self.shell.inertia_kg_m2, y.shell.rotation)
        kinetic = kinetic + rotational_energy_J(self.carriage.inertia_kg_m2, y.carriage.rotation)
        _, n_base, _, relative, _, _ = self._neck(y)
        neck = 0.5 * n_base @ (self.neck.translational_stiffness_N_m * n_base)
        neck = neck + self.neck.bending_energy_J(self.neck.bending_rad(relative))
        thim = 0.5 * self.head.k1_N_m * y.maxwell_node_m @ y.maxwell_node_m
        return kinetic + neck + thim

    def energy_balance_J(self, y: Impactor3DState) -> Float[Array, ""]:
        """Mechanical energy plus contact work and dissipation [J]: constant in time."""
        return self.mechanical_energy_J(y) + y.contact_work_J + y.neck_dissipated_J + y.brain_dissipated_J
