"""Head models: a rigid head and THIM, the Translational Head Injury Model.

Coordinates: one axis along the impact line, positive into the pad, origin at first
contact. A pad force ``F >= 0`` [N] pushes the skull back (towards negative x).
"""

import abc
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._validate import InputError, require_positive
from ..constants import AP_SKULL_MASS_KG, BRAIN_MASS_KG, HEADS, HYBRID_III_HEAD_MASS_KG, LR_SKULL_MASS_KG  # noqa: F401
from .fields import parameter


def _as_array(value: ArrayLike) -> Float[Array, ""]:
    return jnp.asarray(value, dtype=float)


class AbstractHead(eqx.Module):
    """A head that a pad force acts on through its skull.

    Subclasses define the state layout; everything downstream (scenarios, metrics,
    energy bookkeeping) talks to the head only through these methods.
    """

    @abc.abstractmethod
    def initial_state(self, speed_m_s: ArrayLike) -> Float[Array, " n"]:
        """State at first contact, every part moving at ``speed_m_s`` [m/s] into the pad."""

    @abc.abstractmethod
    def vector_field(
        self, state: Float[Array, " n"], pad_force_N: ArrayLike, bulk_force_N: ArrayLike = 0.0
    ) -> Float[Array, " n"]:
        """Time derivative of the state under the pad force [N] on the skull (pushing
        it back, towards -x) and a force [N] along +x on the head's bulk (the neck's)."""

    @abc.abstractmethod
    def bulk_position_m(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Displacement [m] of the head's bulk, where the neck holds it."""

    @abc.abstractmethod
    def bulk_velocity_m_s(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Velocity [m/s] of the head's bulk."""

    @property
    @abc.abstractmethod
    def total_mass_kg(self) -> Float[Array, ""]:
        """Whole-head mass [kg]."""

    @abc.abstractmethod
    def skull_position_m(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Skull displacement [m] into the pad: the pad's stroke."""

    @abc.abstractmethod
    def skull_velocity_m_s(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Skull velocity [m/s] into the pad: the pad's stroke rate."""

    @abc.abstractmethod
    def centre_of_mass_velocity_m_s(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Velocity of the head's centre of mass [m/s]; only the pad force changes it."""

    @abc.abstractmethod
    def relative_displacement_m(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Brain minus skull displacement [m] (THIM's MPS proxy); zero for a rigid head."""

    @abc.abstractmethod
    def spring_deflection_m(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Elastic deflection [m] of the skull-brain spring; zero for a rigid head."""

    @abc.abstractmethod
    def mechanical_energy_J(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Kinetic plus stored elastic energy [J]."""

    @abc.abstractmethod
    def dissipation_power_W(self, state: Float[Array, " n"]) -> Float[Array, ""]:
        """Power [W] dissipated inside the head (THIM's dashpots c1, c2)."""

    @abc.abstractmethod
    def state_scale(self, position_m: ArrayLike, velocity_m_s: ArrayLike) -> Float[Array, " n"]:
        """A state-shaped vector with ``position_m`` [m] at every position and
        ``velocity_m_s`` [m/s] at every velocity: the units to make a state dimensionless."""

    @property
    def state_size(self) -> int:
        """Number of entries of the state."""
        return self.initial_state(0.0).shape[0]

    def linear_row(self, quantity: Callable[[Float[Array, " n"]], Float[Array, ""]]) -> Float[Array, " n"]:
        """Coefficients ``r`` with ``quantity(state) == r @ state``, for a quantity linear
        in the state (a position, a velocity, a displacement between parts): the quantity
        at each unit state. Code that cannot call the methods on its states (CasADi's
        symbolic variables) reads the state layout through this instead of indexing it."""
        return jax.vmap(quantity)(jnp.eye(self.state_size))


class RigidHead(AbstractHead):
    """A single rigid mass. State ``[x, v]`` in [m, m/s]."""

    mass_kg: Float[Array, ""] = parameter(HYBRID_III_HEAD_MASS_KG)

    def __check_init__(self):
        if jnp.ndim(self.mass_kg) != 0:
            raise InputError(f"head mass [kg] must be one number, got shape {list(jnp.shape(self.mass_kg))}")
        require_positive("head mass [kg]", self.mass_kg, f"the Hybrid III head is {HYBRID_III_HEAD_MASS_KG}")

    @property
    def total_mass_kg(self):
        return self.mass_kg

    def initial_state(self, speed_m_s):
        return jnp.stack([jnp.zeros(()), _as_array(speed_m_s)])

    def state_scale(self, position_m, velocity_m_s):
        return jnp.stack([_as_array(position_m), _as_array(velocity_m_s)])

    def vector_field(self, state, pad_force_N, bulk_force_N=0.0):
        return jnp.stack([state[1], (bulk_force_N - pad_force_N) / self.mass_kg])

    def bulk_position_m(self, state):
        return state[0]

    def bulk_velocity_m_s(self, state):
        return state[1]

    def skull_position_m(self, state):
        return state[0]

    def skull_velocity_m_s(self, state):
        return state[1]

    def centre_of_mass_velocity_m_s(self, state):
        return state[1]

    def relative_displacement_m(self, state):
        return jnp.zeros_like(state[0])

    def spring_deflection_m(self, state):
        return jnp.zeros_like(state[0])

    def mechanical_energy_J(self, state):
        return 0.5 * self.mass_kg * state[1] ** 2

    def dissipation_power_W(self, state):
        return jnp.zeros_like(state[0])


# THIM coupling calibrated, not published: the paper gives no k1, c1, c2, so they are
# fitted by gradient descent to its energy partition under the constant optimal force
# (experiments/calibrate_thim.py; fit and provenance in helmetopt/data/thim_calibration.json).
CALIBRATED_K1_N_M = 1.0744e7
CALIBRATED_C1_N_S_M = 2.2344e4
CALIBRATED_C2_N_S_M = 1.0855e3


class THIM(AbstractHead):
    """Two-mass head (skull and brain) with a spring-dashpot (k1, c1) branch in series
    and a parallel dashpot c2, after Stalnaker et al.; paper eq. 1 with its two typos
    corrected (docs/model.md section 2)::

        M_s a_s = -F + k1 (x_1 - x_s) + c2 (v_b - v_s)
        M_b a_b =    - k1 (x_1 - x_s) - c2 (v_b - v_s)
        dx_1/dt = v_b - (k1 / c1) (x_1 - x_s)

    State ``[x_s, x_b, x_1, v_s, v_b]`` in [m, m, m, m/s, m/s]. Masses are the paper's
    (citing Willinger et al.); k1, c1, c2 are NOT published: the defaults are calibrated,
    not the paper's. They are CALIBRATED (Adam on log-parameters through the exact ZOH
    step) so that F = M v0^2/(2D) held until the head stops reproduces the paper's
    energy partition over its 6 cases (targets and fit: docs/model.md section 2).
    """

    skull_mass_kg: Float[Array, ""] = parameter()
    brain_mass_kg: Float[Array, ""] = parameter()
    k1_N_m: Float[Array, ""] = parameter(CALIBRATED_K1_N_M)
    c1_N_s_m: Float[Array, ""] = parameter(CALIBRATED_C1_N_S_M)
    c2_N_s_m: Float[Array, ""] = parameter(CALIBRATED_C2_N_S_M)

    def __check_init__(self):
        require_positive("THIM skull mass [kg]", self.skull_mass_kg, f"the paper's A-P skull is {AP_SKULL_MASS_KG}")
        require_positive("THIM brain mass [kg]", self.brain_mass_kg, f"the paper's brain is {BRAIN_MASS_KG}")
        require_positive("THIM k1 [N/m]", self.k1_N_m)
        require_positive("THIM c1 [N s/m]", self.c1_N_s_m)
        require_positive("THIM c2 [N s/m]", self.c2_N_s_m)

    @classmethod
    def anterior_posterior(cls, **coupling) -> "THIM":
        """Front (A-P) impacts: M_s = 0.45 kg, M_b = 4.09 kg (paper, after Willinger)."""
        return cls(AP_SKULL_MASS_KG, BRAIN_MASS_KG, **coupling)

    @classmethod
    def lateral(cls, **coupling) -> "THIM":
        """Side (L-R) impacts: M_s = 0.25 kg, M_b = 4.09 kg (paper, after Willinger)."""
        return cls(LR_SKULL_MASS_KG, BRAIN_MASS_KG, **coupling)

    @property
    def total_mass_kg(self):
        return self.skull_mass_kg + self.brain_mass_kg

    def initial_state(self, speed_m_s):
        speed = _as_array(speed_m_s)
        zero = jnp.zeros_like(speed)
        return jnp.stack([zero, zero, zero, speed, speed])

    def state_scale(self, position_m, velocity_m_s):
        position, velocity = _as_array(position_m), _as_array(velocity_m_s)
        return jnp.stack([position, position, position, velocity, velocity])

    def state_matrices(self) -> tuple[Float[Array, "5 5"], Float[Array, " 5"]]:
        """``(A, b)`` of the linear model ``dx/dt = A x + b F`` with F [N] on the skull."""
        m_s, m_b = self.skull_mass_kg, self.brain_mass_kg
        k1, c1, c2 = self.k1_N_m, self.c1_N_s_m, self.c2_N_s_m
        zero = jnp.zeros(())
        a = jnp.array(
            [
                [zero, zero, zero, 1.0, zero],
                [zero, zero, zero, zero, 1.0],
                [k1 / c1, zero, -k1 / c1, zero, 1.0],
                [-k1 / m_s, zero, k1 / m_s, -c2 / m_s, c2 / m_s],
                [k1 / m_b, zero, -k1 / m_b, c2 / m_b, -c2 / m_b],
            ]
        )
        b = jnp.array([zero, zero, zero, -1.0 / m_s, zero])
        return a, b

    def vector_field(self, state, pad_force_N, bulk_force_N=0.0):
        a, b = self.state_matrices()
        bulk = jnp.zeros(5).at[4].set(1.0 / self.brain_mass_kg)
        return a @ state + b * pad_force_N + bulk * bulk_force_N

    def bulk_position_m(self, state):
        """The brain mass (4.09 of 4.54 kg) is the head's bulk: the neck holds it."""
        return state[1]

    def bulk_velocity_m_s(self, state):
        return state[4]

    def skull_position_m(self, state):
        return state[0]

    def skull_velocity_m_s(self, state):
        return state[3]

    def centre_of_mass_velocity_m_s(self, state):
        return (self.skull_mass_kg * state[3] + self.brain_mass_kg * state[4]) / self.total_mass_kg

    def relative_displacement_m(self, state):
        return state[1] - state[0]

    def spring_deflection_m(self, state):
        return state[2] - state[0]

    def mechanical_energy_J(self, state):
        kinetic = 0.5 * (self.skull_mass_kg * state[3] ** 2 + self.brain_mass_kg * state[4] ** 2)
        return kinetic + 0.5 * self.k1_N_m * (state[2] - state[0]) ** 2

    def dissipation_power_W(self, state):
        branch_force = self.k1_N_m * (state[2] - state[0])
        return branch_force**2 / self.c1_N_s_m + self.c2_N_s_m * (state[4] - state[3]) ** 2

    def creep_bound_m(self, speed_m_s: ArrayLike) -> Float[Array, ""]:
        """Permanent brain-skull offset ``M_b v0 / (c1 + c2)`` [m] once the head has
        stopped: a lower bound on max |x_b - x_s| for any force that stops the head."""
        return self.brain_mass_kg * _as_array(speed_m_s) / (self.c1_N_s_m + self.c2_N_s_m)


def build_head(name: str, rigid_mass_kg: ArrayLike | None = None) -> AbstractHead:
    """The head model called ``name`` (a key of :data:`HEADS`); ``rigid_mass_kg`` [kg]
    sets the rigid head's mass (default the Hybrid III's) and is refused for THIM, whose
    masses are the published ones."""
    if name not in _HEAD_BUILDERS:
        raise InputError(f"unknown head {name!r}; choose one of: {', '.join(HEADS)}")
    if name == "rigid":
        return RigidHead(HYBRID_III_HEAD_MASS_KG if rigid_mass_kg is None else rigid_mass_kg)
    if rigid_mass_kg is not None:
        raise InputError(
            f"a head mass ({rigid_mass_kg} kg) applies to the rigid head only; THIM uses its published masses"
        )
    return _HEAD_BUILDERS[name]()


_HEAD_BUILDERS: dict[str, Callable[[], AbstractHead]] = {
    "rigid": RigidHead,
    "thim-ap": THIM.anterior_posterior,
    "thim-lr": THIM.lateral,
}
"""Head name -> builder, one per key of :data:`HEADS`: a name is built by its own entry,
never by a fallback."""
if tuple(_HEAD_BUILDERS) != tuple(HEADS):
    raise ImportError(f"head builders {tuple(_HEAD_BUILDERS)} and HEADS {tuple(HEADS)} must name the same heads")
