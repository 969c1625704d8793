"""Planar reduced-order model of the NFL linear-impactor test (REFERENCE section 5).

Along the impact line, in the head's frame (coordinate ``y`` positive towards the
ram, so that THIM's "into the pad" is +y): a ram of mass ``m_r`` arrives at speed v0
and strikes the helmet shell (struck mass ``m_h``) through a lossy spring (the ram cap
and the shell's bending); the shell compresses the helmet pad against the skull; THIM
(skull and brain masses) carries the head's translation; the neck joins the head
(THIM's brain mass, the bulk of the head) to a carriage of 17.7 kg sliding on the
table. The head also rotates rigidly by ``theta`` about its centre of gravity: the
impact line passes an eccentricity ``e`` [m] from the CG, so the force on the head
gives a torque ``-e F`` and the contact point moves by ``e theta``. At facemask
locations a share ``f`` of the ram's footprint lands on the facemask, which bypasses
the shell and the absorber and loads the head straight from the ram::

    s_p = y_s + e theta - y_h     (pad stroke)      s_h = y_h - y_r   (shell spring)
    s_m = y_s + e theta - y_r     (facemask path)
    F_p = (1 - f) F_pad(s_p, s_p') + F_bottom(s_p - D);   F_m = f F_mask(s_m, s_m')
    m_r y_r'' = F_shell(s_h, s_h') + F_m;   m_h y_h'' = F_p - F_shell
    THIM(F_p + F_m) on the skull, plus the neck force N on the brain mass
    N = -k_n (y_b - y_c) - c_n (v_b - v_c);   m_c y_c'' = -N
    I theta'' = -e (F_p + F_m) - k_t theta - c_t theta'

Small rotations: the lever arm stays ``e``, which keeps the model's energy and
momentum bookkeeping exact (linear kinematics). What it is not: no 3-D head kinematics,
no shell mass or shell bending, no neck moment arm from the occipital condyles, no
friction of the ram or the carriage; a ranking tool next to the paper's LS-DYNA FE.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..models.lossy_spring import LossySpring
from ..models.head import THIM
from ..models.pads.base import AbstractPad, BottomingContact

THIM_BRAIN_STATE = 4
"""Index of THIM's brain velocity in its state ``[x_s, x_b, x_1, v_s, v_b]``."""


class ImpactorRig(eqx.Module):
    """The rig's bodies and the Hybrid III neck, shared by every test.

    Ram, struck-shell and carriage masses [kg]; neck translational stiffness [N/m] and
    damping [N s/m] along the impact line; neck rotational stiffness [N m/rad] and
    damping [N m s/rad]; head moment of inertia [kg m^2] about the rotation axis.
    Provenance of each value: ``helmetopt/data/nfl_test_matrix.toml``.
    """

    ram_mass_kg: Float[Array, ""]
    shell_mass_kg: Float[Array, ""]
    carriage_mass_kg: Float[Array, ""]
    neck_stiffness_N_m: Float[Array, ""]
    neck_damping_N_s_m: Float[Array, ""]
    neck_rotational_stiffness_N_m_rad: Float[Array, ""]
    neck_rotational_damping_N_m_s_rad: Float[Array, ""]
    head_inertia_kg_m2: Float[Array, ""]


class ImpactorState(eqx.Module):
    """ODE state: THIM's five, ram, shell, carriage and head rotation, and running
    energies [J] (work done on the contacts, dissipated in the neck and in the brain)."""

    head: Float[Array, " 5"]
    ram_position_m: Float[Array, ""]
    ram_velocity_m_s: Float[Array, ""]
    shell_position_m: Float[Array, ""]
    shell_velocity_m_s: Float[Array, ""]
    carriage_position_m: Float[Array, ""]
    carriage_velocity_m_s: Float[Array, ""]
    rotation_rad: Float[Array, ""]
    angular_velocity_rad_s: Float[Array, ""]
    contact_work_J: Float[Array, ""]
    neck_dissipated_J: Float[Array, ""]
    brain_dissipated_J: Float[Array, ""]


class LinearImpactor(eqx.Module):
    """One impact: the rig, the head, the pad and the location's geometry.

    ``eccentricity_m`` is the impact line's moment arm about the head CG [m];
    ``facemask_fraction`` the share [0, 1] of the ram's footprint on the facemask.
    """

    rig: ImpactorRig
    head: THIM
    pad: AbstractPad
    shell: LossySpring
    facemask: LossySpring
    eccentricity_m: Float[Array, ""]
    facemask_fraction: Float[Array, ""]
    bottoming: BottomingContact = BottomingContact()

    def initial_state(self, speed_m_s: ArrayLike) -> ImpactorState:
        """Everything at rest at first contact except the ram, at ``speed_m_s`` [m/s]."""
        speed = jnp.asarray(speed_m_s, dtype=float)
        zero = jnp.zeros_like(speed)
        return ImpactorState(jnp.zeros(5), zero, -speed, zero, zero, zero, zero, zero, zero, zero, zero, zero)

    def _contact_point(self, y: ImpactorState) -> tuple[Float[Array, ""], Float[Array, ""]]:
        """Position [m] and velocity [m/s] of the head's point on the impact line."""
        e = self.eccentricity_m
        return (
            self.head.skull_position_m(y.head) + e * y.rotation_rad,
            self.head.skull_velocity_m_s(y.head) + e * y.angular_velocity_rad_s,
        )

    def stroke_m(self, y: ImpactorState) -> Float[Array, ""]:
        """Pad compression [m]: head contact point minus shell."""
        return self._contact_point(y)[0] - y.shell_position_m

    def stroke_rate_m_s(self, y: ImpactorState) -> Float[Array, ""]:
        """Rate of pad compression [m/s]."""
        return self._contact_point(y)[1] - y.shell_velocity_m_s

    def contact_strokes_m(self, y: ImpactorState) -> Float[Array, " 3"]:
        """Compressions [m] of the three contacts: pad (head point minus shell), facemask
        path (head point minus ram) and ram-shell spring (shell minus ram)."""
        point = self._contact_point(y)[0]
        return jnp.stack([point - y.shell_position_m, point - y.ram_position_m, y.shell_position_m - y.ram_position_m])

    def contact_rates_m_s(self, y: ImpactorState) -> Float[Array, " 3"]:
        """Compression rates [m/s] of the three contacts, in the order of the strokes."""
        point = self._contact_point(y)[1]
        return jnp.stack(
            [point - y.shell_velocity_m_s, point - y.ram_velocity_m_s, y.shell_velocity_m_s - y.ram_velocity_m_s]
        )

    def contact_forces_N(self, strokes_m: Float[Array, " 3"], rates_m_s: Float[Array, " 3"]) -> Float[Array, " 3"]:
        """Forces [N] of the pad (absorber share plus bottoming out), the facemask path
        (its share of the footprint) and the ram-shell spring: the model's only
        nonlinearity, a function of each contact's own stroke and rate."""
        f = self.facemask_fraction
        pad = (1.0 - f) * self.pad.force_N(strokes_m[0], rates_m_s[0])
        pad = pad + self.bottoming.force_N(strokes_m[0] - self.pad.max_stroke_m)
        mask = f * self.facemask.force_N(strokes_m[1], rates_m_s[1])
        return jnp.stack([pad, mask, self.shell.force_N(strokes_m[2], rates_m_s[2])])

    def _forces(self, y: ImpactorState) -> Float[Array, " 3"]:
        return self.contact_forces_N(self.contact_strokes_m(y), self.contact_rates_m_s(y))

    def pad_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Force [N] through the absorber's share of the footprint, with bottoming out."""
        return self._forces(y)[0]

    def contact_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Total force on the head [N]: through the pad and through the facemask."""
        return self._force_on_head_N(y, None)

    def neck_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Neck force [N] on the head, along +y (the carriage feels the opposite)."""
        rig = self.rig
        stretch = y.head[1] - y.carriage_position_m
        return -rig.neck_stiffness_N_m * stretch - rig.neck_damping_N_s_m * (y.head[THIM_BRAIN_STATE] - y.carriage_velocity_m_s)

    def neck_torque_N_m(self, y: ImpactorState) -> Float[Array, ""]:
        """Neck torque [N m] on the head about its rotation axis."""
        rig = self.rig
        return -rig.neck_rotational_stiffness_N_m_rad * y.rotation_rad - rig.neck_rotational_damping_N_m_s_rad * y.angular_velocity_rad_s

    def vector_field(self, t, y: ImpactorState, args) -> ImpactorState:
        """Time derivative of the state (the equations in the module docstring)."""
        return self.dynamics(y, self._forces(y))

    def dynamics(self, y: ImpactorState, forces_N: Float[Array, " 3"]) -> ImpactorState:
        """Time derivative under given contact forces [N] (pad, facemask, shell spring):
        linear in the mechanical state and the forces, the form the fixed-step solver
        reads its matrices from. The energy accumulators are the only nonlinear part."""
        rig = self.rig
        pad, mask, shell = forces_N[0], forces_N[1], forces_N[2]
        force = pad + mask
        neck = self.neck_force_N(y)
        head_rate = self.head.vector_field(y.head, force)
        head_rate = head_rate.at[THIM_BRAIN_STATE].add(neck / self.head.brain_mass_kg)
        relative_neck_velocity = y.head[THIM_BRAIN_STATE] - y.carriage_velocity_m_s
        neck_power = (
            rig.neck_damping_N_s_m * relative_neck_velocity**2
            + rig.neck_rotational_damping_N_m_s_rad * y.angular_velocity_rad_s**2
        )
        torque = -self.eccentricity_m * force + self.neck_torque_N_m(y)
        return ImpactorState(
            head=head_rate,
            ram_position_m=y.ram_velocity_m_s,
            ram_velocity_m_s=(shell + mask) / rig.ram_mass_kg,
            shell_position_m=y.shell_velocity_m_s,
            shell_velocity_m_s=(pad - shell) / rig.shell_mass_kg,
            carriage_position_m=y.carriage_velocity_m_s,
            carriage_velocity_m_s=-neck / rig.carriage_mass_kg,
            rotation_rad=y.angular_velocity_rad_s,
            angular_velocity_rad_s=torque / rig.head_inertia_kg_m2,
            contact_work_J=forces_N @ self.contact_rates_m_s(y),
            neck_dissipated_J=neck_power,
            brain_dissipated_J=self.head.dissipation_power_W(y.head),
        )

    def _force_on_head_N(self, y: ImpactorState, forces_N: Float[Array, " 3"] | None) -> Float[Array, ""]:
        forces = self._forces(y) if forces_N is None else forces_N
        return forces[0] + forces[1]

    def head_accel_m_s2(self, y: ImpactorState, forces_N: Float[Array, " 3"] | None = None) -> Float[Array, ""]:
        """Head-CG acceleration [m/s^2] along +y: contact plus neck force over the head
        mass (what the Hybrid III's CG accelerometer reads along the impact line).
        ``forces_N``: the three contact forces [N] if the solver has them (the fixed-step
        solver's, at the step's end), else they are evaluated at ``y``."""
        return (self.neck_force_N(y) - self._force_on_head_N(y, forces_N)) / self.head.total_mass_kg

    def angular_accel_rad_s2(self, y: ImpactorState, forces_N: Float[Array, " 3"] | None = None) -> Float[Array, ""]:
        """Head angular acceleration [rad/s^2]; ``forces_N`` as for :meth:`head_accel_m_s2`."""
        torque = -self.eccentricity_m * self._force_on_head_N(y, forces_N) + self.neck_torque_N_m(y)
        return torque / self.rig.head_inertia_kg_m2

    def momentum_kg_m_s(self, y: ImpactorState) -> Float[Array, ""]:
        """Linear momentum along the impact line [kg m/s]: conserved (no external force)."""
        head = self.head
        return (
            self.rig.ram_mass_kg * y.ram_velocity_m_s
            + self.rig.shell_mass_kg * y.shell_velocity_m_s
            + head.total_mass_kg * head.centre_of_mass_velocity_m_s(y.head)
            + self.rig.carriage_mass_kg * y.carriage_velocity_m_s
        )

    def mechanical_energy_J(self, y: ImpactorState) -> Float[Array, ""]:
        """Kinetic energy of every body plus the elastic energy in the head and neck [J].
        With the contact work and the neck and brain dissipation it sums to the ram's
        initial kinetic energy."""
        rig = self.rig
        kinetic = 0.5 * (
            rig.ram_mass_kg * y.ram_velocity_m_s**2
            + rig.shell_mass_kg * y.shell_velocity_m_s**2
            + rig.carriage_mass_kg * y.carriage_velocity_m_s**2
            + rig.head_inertia_kg_m2 * y.angular_velocity_rad_s**2
        )
        neck_elastic = 0.5 * (
            rig.neck_stiffness_N_m * (y.head[1] - y.carriage_position_m) ** 2
            + rig.neck_rotational_stiffness_N_m_rad * y.rotation_rad**2
        )
        return kinetic + neck_elastic + self.head.mechanical_energy_J(y.head)
