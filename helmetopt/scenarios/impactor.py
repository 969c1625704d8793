"""Planar reduced-order model of the NFL linear-impactor test (docs/model.md sections 5, 12).

Along the impact line, in the head's frame (coordinate ``y`` positive towards the
ram, so that THIM's "into the pad" is +y): a ram of mass ``m_r`` arrives at speed v0
and strikes the helmet shell (struck mass ``m_h``) through a lossy spring (the ram cap
and the shell's bending); the shell compresses the helmet pad against the skull; THIM
(skull and brain masses) carries the head's translation. The head also turns by
``theta`` about its centre of gravity (``theta > 0``: the top of the head moves away
from the ram). The impact line passes an eccentricity ``e`` [m] below the CG, so the
contact point moves by ``e theta``; the neck holds the head at the occipital condyles
(OC), ``L`` [m] below the CG, which move by ``y_b + L theta``: a shear spring joins
the OC to a carriage of 17.7 kg sliding on the table, and the neck's bending joint
resists ``theta`` with the Hybrid III moment law ``M`` (helmetopt.models.neck). At
facemask locations a share ``f`` of the ram's footprint lands on the facemask, which
bypasses the shell and the absorber and loads the head straight from the ram::

    s_p = y_s + e theta - y_h     (pad stroke)      s_h = y_h - y_r   (shell spring)
    s_m = y_s + e theta - y_r     (facemask path)
    F_p = (1 - f) F_pad(s_p, s_p') + F_bottom(s_p - D);   F_m = f F_mask(s_m, s_m')
    m_r y_r'' = F_shell(s_h, s_h') + F_m;   m_h y_h'' = F_p - F_shell
    THIM(F_p + F_m) on the skull, plus the neck force N on the brain mass
    N = -k_n (y_b + L theta - y_c) - c_n (v_b + L theta' - v_c);   m_c y_c'' = -N
    I theta'' = -e (F_p + F_m) + L N - M(theta, theta')

Small rotations: the lever arms stay ``e`` and ``L``, which keeps the model's momentum
bookkeeping exact and the motion linear in the state apart from the contacts and the
neck's bending law. The four nonlinear laws (pad, facemask, shell spring, neck
bending) each depend on their own stroke and rate only, the form the fixed-step solver
needs. What it is not: no 3-D head kinematics, no shell bending modes, no friction of
the ram or the carriage; a ranking tool next to the paper's LS-DYNA FE.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .._validate import require_positive
from ..models.fields import parameter
from ..models.head import THIM
from ..models.lossy_spring import LossySpring
from ..models.neck import PlanarNeck
from ..models.pads.base import AbstractPad, BottomingContact, pad_bottomed_out


class ImpactorRig(eqx.Module):
    """The rig's bodies, shared by every test: ram, struck-shell and carriage masses
    [kg]. Provenance of each value: ``helmetopt/data/nfl_test_matrix.toml``."""

    ram_mass_kg: Float[Array, ""] = parameter()
    shell_mass_kg: Float[Array, ""] = parameter()
    carriage_mass_kg: Float[Array, ""] = parameter()

    def __check_init__(self):
        require_positive("ram mass [kg]", self.ram_mass_kg, "the Pellman ram is 14.2")
        require_positive("shell mass [kg]", self.shell_mass_kg)
        require_positive("carriage mass [kg]", self.carriage_mass_kg, "the paper's carriage is 17.7")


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
    """One impact: the rig, the head and neck, the pad and the location's geometry.

    ``eccentricity_m`` is the impact line's moment arm below the head CG [m];
    ``facemask_fraction`` the share [0, 1] of the ram's footprint on the facemask;
    ``neck`` the bending law for this impact direction, with the head's inertia and
    the OC's position and shear spring (``neck.head_neck``).
    """

    rig: ImpactorRig
    head: THIM
    neck: PlanarNeck
    pad: AbstractPad
    shell: LossySpring
    facemask: LossySpring
    eccentricity_m: Float[Array, ""]
    facemask_fraction: Float[Array, ""]
    bottoming: BottomingContact = eqx.field(default_factory=BottomingContact)

    def initial_state(self, speed_m_s: ArrayLike) -> ImpactorState:
        """Everything at rest at first contact except the ram, at ``speed_m_s`` [m/s]."""
        speed = jnp.asarray(speed_m_s, dtype=float)
        zero = jnp.zeros_like(speed)
        head_at_rest = self.head.initial_state(0.0)
        return ImpactorState(head_at_rest, zero, -speed, zero, zero, zero, zero, zero, zero, zero, zero, zero)

    def bottomed_out(self, stroke_used_m: ArrayLike) -> Bool[Array, "*n"]:
        """Whether the pad bottomed out at this stroke used [m]: past the stroke by more
        than the end stop's onset width, so that the stop is carrying load, not just
        touching (the fixed-step solver leaves the closed-form liquid helmet micrometres
        past the stroke with the stop carrying little; docs/model.md section 3)."""
        return pad_bottomed_out(stroke_used_m, self.pad.max_stroke_m, self.bottoming.onset_width_m)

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

    def contact_strokes_m(self, y: ImpactorState) -> Float[Array, " 4"]:
        """Strokes of the four nonlinear laws: pad (head point minus shell), facemask
        path (head point minus ram), ram-shell spring (shell minus ram) [m], and the
        neck's bending, the head rotation [rad]."""
        point = self._contact_point(y)[0]
        return jnp.stack(
            [
                point - y.shell_position_m,
                point - y.ram_position_m,
                y.shell_position_m - y.ram_position_m,
                y.rotation_rad,
            ]
        )

    def contact_rates_m_s(self, y: ImpactorState) -> Float[Array, " 4"]:
        """Rates of the four strokes [m/s, m/s, m/s, rad/s], in their order."""
        point = self._contact_point(y)[1]
        return jnp.stack(
            [
                point - y.shell_velocity_m_s,
                point - y.ram_velocity_m_s,
                y.shell_velocity_m_s - y.ram_velocity_m_s,
                y.angular_velocity_rad_s,
            ]
        )

    def contact_forces_N(self, strokes_m: Float[Array, " 4"], rates_m_s: Float[Array, " 4"]) -> Float[Array, " 4"]:
        """Generalised forces of the four laws: pad (absorber share plus bottoming out),
        facemask path (its share of the footprint) and ram-shell spring [N], and the
        neck's bending moment against ``theta`` [N m]: the model's only nonlinearity,
        each a function of its own stroke and rate."""
        f = self.facemask_fraction
        pad = (1.0 - f) * self.pad.force_N(strokes_m[0], rates_m_s[0])
        pad = pad + self.bottoming.force_N(strokes_m[0] - self.pad.max_stroke_m)
        mask = f * self.facemask.force_N(strokes_m[1], rates_m_s[1])
        shell = self.shell.force_N(strokes_m[2], rates_m_s[2])
        return jnp.stack([pad, mask, shell, self.neck.moment_N_m(strokes_m[3], rates_m_s[3])])

    def energy_accumulators(self, y: ImpactorState) -> tuple:
        """The running energies [J]: integrals of nonlinear powers, which a solver of the
        linear part (:class:`~helmetopt.solvers.ExponentialDIRKSolver`) does not integrate.
        (Not annotated as arrays: the solvers call it on marker trees, and
        ``eqx.tree_at`` on wrapped leaves.)"""
        return y.contact_work_J, y.neck_dissipated_J, y.brain_dissipated_J

    def _forces(self, y: ImpactorState) -> Float[Array, " 4"]:
        return self.contact_forces_N(self.contact_strokes_m(y), self.contact_rates_m_s(y))

    def pad_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Force [N] through the absorber's share of the footprint, with bottoming out."""
        return self._forces(y)[0]

    def contact_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Total force on the head [N]: through the pad and through the facemask."""
        return self._force_on_head_N(y, None)

    def _oc_shear(self, y: ImpactorState) -> tuple[Float[Array, ""], Float[Array, ""]]:
        """The OC's displacement and velocity along +y relative to the carriage."""
        lever = self.neck.head_neck.oc_below_cg_m
        head = self.head
        return (
            head.bulk_position_m(y.head) + lever * y.rotation_rad - y.carriage_position_m,
            head.bulk_velocity_m_s(y.head) + lever * y.angular_velocity_rad_s - y.carriage_velocity_m_s,
        )

    def neck_force_N(self, y: ImpactorState) -> Float[Array, ""]:
        """Neck shear force [N] on the head at the OC, along +y (the carriage feels the
        opposite)."""
        stretch, rate = self._oc_shear(y)
        neck = self.neck.head_neck
        return -neck.shear_stiffness_N_m * stretch - neck.shear_damping_N_s_m * rate

    def _torque_N_m(self, y: ImpactorState, forces_N: Float[Array, " 4"]) -> Float[Array, ""]:
        """Torque [N m] on the head about its CG: contacts, neck shear at the OC, bending."""
        lever = self.neck.head_neck.oc_below_cg_m
        return -self.eccentricity_m * (forces_N[0] + forces_N[1]) + lever * self.neck_force_N(y) - forces_N[3]

    @property
    def head_inertia_kg_m2(self) -> Float[Array, ""]:
        """Head moment of inertia about its CG [kg m^2]."""
        return self.neck.head_neck.head_inertia_kg_m2

    def vector_field(self, t, y: ImpactorState, args) -> ImpactorState:
        """Time derivative of the state (the equations in the module docstring)."""
        return self.dynamics(y, self._forces(y))

    def dynamics(self, y: ImpactorState, forces_N: Float[Array, " 4"]) -> ImpactorState:
        """Time derivative under given generalised forces (pad, facemask, shell spring
        [N], neck bending [N m]): linear in the mechanical state and the forces, the
        form the fixed-step solver reads its matrices from. The energy accumulators are
        the only nonlinear part."""
        rig = self.rig
        pad, mask, shell = forces_N[0], forces_N[1], forces_N[2]
        neck = self.neck_force_N(y)
        head_rate = self.head.vector_field(y.head, pad + mask, neck)
        _, shear_rate = self._oc_shear(y)
        neck_power = self.neck.head_neck.shear_damping_N_s_m * shear_rate**2 + self.neck.dissipation_power_W(
            y.rotation_rad, y.angular_velocity_rad_s
        )
        return ImpactorState(
            head=head_rate,
            ram_position_m=y.ram_velocity_m_s,
            ram_velocity_m_s=(shell + mask) / rig.ram_mass_kg,
            shell_position_m=y.shell_velocity_m_s,
            shell_velocity_m_s=(pad - shell) / rig.shell_mass_kg,
            carriage_position_m=y.carriage_velocity_m_s,
            carriage_velocity_m_s=-neck / rig.carriage_mass_kg,
            rotation_rad=y.angular_velocity_rad_s,
            angular_velocity_rad_s=self._torque_N_m(y, forces_N) / self.head_inertia_kg_m2,
            # The neck's bending work is not contact work: its stored part is in the
            # mechanical energy and its lost part in neck_dissipated_J.
            contact_work_J=forces_N[:3] @ self.contact_rates_m_s(y)[:3],
            neck_dissipated_J=neck_power,
            brain_dissipated_J=self.head.dissipation_power_W(y.head),
        )

    def _force_on_head_N(self, y: ImpactorState, forces_N: Float[Array, " 4"] | None) -> Float[Array, ""]:
        forces = self._forces(y) if forces_N is None else forces_N
        return forces[0] + forces[1]

    def head_accel_m_s2(self, y: ImpactorState, forces_N: Float[Array, " 4"] | None = None) -> Float[Array, ""]:
        """Head-CG acceleration [m/s^2] along +y: contact plus neck force over the head
        mass (what the Hybrid III's CG accelerometer reads along the impact line).
        ``forces_N``: the four generalised forces if the solver has them (the fixed-step
        solver's, at the step's end), else they are evaluated at ``y``."""
        return (self.neck_force_N(y) - self._force_on_head_N(y, forces_N)) / self.head.total_mass_kg

    def angular_accel_rad_s2(self, y: ImpactorState, forces_N: Float[Array, " 4"] | None = None) -> Float[Array, ""]:
        """Head angular acceleration [rad/s^2]; ``forces_N`` as for :meth:`head_accel_m_s2`."""
        forces = self._forces(y) if forces_N is None else forces_N
        return self._torque_N_m(y, forces) / self.head_inertia_kg_m2

    def oc_moment_N_m(self, y: ImpactorState, forces_N: Float[Array, " 4"] | None = None) -> Float[Array, ""]:
        """The neck's bending moment about the OC [N m], against ``theta``."""
        forces = self._forces(y) if forces_N is None else forces_N
        return forces[3]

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
            + self.head_inertia_kg_m2 * y.angular_velocity_rad_s**2
        )
        stretch, _ = self._oc_shear(y)
        neck_elastic = 0.5 * self.neck.head_neck.shear_stiffness_N_m * stretch**2
        neck_elastic = neck_elastic + self.neck.elastic_energy_J(y.rotation_rad)
        return kinetic + neck_elastic + self.head.mechanical_energy_J(y.head)
