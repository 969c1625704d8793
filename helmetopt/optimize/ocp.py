"""Optimal control of the pad force on THIM (paper sec. 2, Fig. 6; Vahid Alizadeh et al.).

Direct transcription: the force is held constant over ``N`` equal intervals of a free
final time ``t_f`` and the linear THIM is stepped exactly (:mod:`.zoh`); a force-free
window of at least 20 ms follows ``t_f`` and is stepped exactly too.

The formulation (:class:`~.ocp_variants.Paper`, :class:`~.ocp_variants.WellPosed`) and
the objective (:class:`~.ocp_variants.Delta`, :class:`~.ocp_variants.Elastic`) are typed
objects (:mod:`.ocp_variants`). ``paper`` is the paper's literal statement, ill-posed:
:class:`OCPSolution` reports its degeneracy instead of hiding it. ``wellposed`` stops the
whole head and caps the force.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from .._validate import InputError, require_positive
from ..constants import PAPER_SPEEDS_M_S
from ..models.head import THIM
from .auglag import AugmentedLagrangian
from .ocp_variants import (
    FORMULATIONS,
    OBJECTIVES,
    AbstractFormulation,
    AbstractOCPObjective,
    Elastic,
    LinearObjective,
    WellPosed,
)
from .zoh import EnergyPartition, constant_force_N, energy_partition, free_response_map, simulate_zoh

PAPER_STROKES_M = (0.05, 0.03)
DIRECTIONS = {"ap": THIM.anterior_posterior, "lr": THIM.lateral}

# Degeneracy thresholds of the ``paper`` formulation (the collapse IPOPT shows on the
# paper's literal statement: t_f below 1 ms, forces of tens to hundreds of kN, brain moving).
COLLAPSED_FINAL_TIME_S = 1e-3
FORCE_SPIKE_FACTOR = 10.0
LEFT_MOMENTUM_FRACTION = 0.1


class ImpactCase(eqx.Module):
    """One head at ``speed_m_s`` [m/s] onto a pad of stroke ``stroke_m`` [m]."""

    head: THIM
    speed_m_s: Float[Array, ""]
    stroke_m: Float[Array, ""]

    def __init__(self, head: THIM, speed_m_s: ArrayLike, stroke_m: ArrayLike):
        require_positive("impact speed [m/s]", speed_m_s)
        require_positive("stroke [m]", stroke_m)
        self.head = head
        self.speed_m_s = jnp.asarray(speed_m_s, dtype=float)
        self.stroke_m = jnp.asarray(stroke_m, dtype=float)

    @property
    def constant_force_N(self) -> Float[Array, ""]:
        return constant_force_N(self.head, self.speed_m_s, self.stroke_m)

    @property
    def stopping_time_s(self) -> Float[Array, ""]:
        """``2 D / v0`` [s]: when the constant force stops the head."""
        return 2 * self.stroke_m / self.speed_m_s


def paper_cases(directions=("ap", "lr"), **coupling) -> ImpactCase:
    """The paper's cases v0 in {5.5, 7.4, 9.3} m/s x D in {50, 30} mm for each direction,
    stacked on a leading axis (``len(directions) * 6`` cases), directions outermost."""
    cases = [
        ImpactCase(DIRECTIONS[d](**coupling), v, stroke)
        for d in directions
        for stroke in PAPER_STROKES_M
        for v in PAPER_SPEEDS_M_S
    ]
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *cases)


class OCPSolution(eqx.Module):
    """Optimum of one case (SI units). ``objective_m`` is the optimised quantity;
    both maxima are over the impact nodes and the free window, whatever the formulation.
    ``converged``: constraints met to ``converged_violation`` (scaled); optimality is not
    certified (the CasADi reference checks it). ``degenerate``: t_f below 1 ms, a force
    above ten times ``M v0^2/(2D)``, or more than 10 % of the head's momentum still in
    the brain at t_f (``brain_momentum_fraction``)."""

    force_N: Float[Array, " n"]
    time_s: Float[Array, " n+1"]
    states: Float[Array, "n+1 5"]
    free_time_s: Float[Array, " m"]
    free_states: Float[Array, "m 5"]
    final_time_s: Float[Array, ""]
    objective_m: Float[Array, ""]
    max_relative_displacement_m: Float[Array, ""]
    max_spring_deflection_m: Float[Array, ""]
    creep_bound_m: Float[Array, ""]
    energy: EnergyPartition
    constant_force_objective_m: Float[Array, ""]
    max_violation: Float[Array, ""]
    converged: Bool[Array, ""]
    brain_momentum_fraction: Float[Array, ""]
    final_time_collapsed: Bool[Array, ""]
    force_spike: Bool[Array, ""]
    degenerate: Bool[Array, ""]


class ForceOCP(eqx.Module):
    """The transcribed problem; :meth:`solve` / :meth:`solve_batch` run the JAX solver.

    Decision vector (scaled): forces ``F / F_c`` with ``F_c = M v0^2/(2D)``,
    ``t_f / (2D/v0) = exp(theta)``, and the epigraph variable ``s`` (objective over its
    constant-force value), so every quantity the solver sees is of order one. ``F >= 0``
    is a constraint, not a reparameterisation: the ``elastic`` optimum puts the force on
    zero at the start of the short stops, which ``F = F_c softplus(u)`` reaches only as
    ``u -> -inf``, with a vanishing gradient.
    """

    formulation: AbstractFormulation = WellPosed()
    objective: AbstractOCPObjective = Elastic()
    num_intervals: int = eqx.field(static=True, default=40)
    free_response_s: float = eqx.field(static=True, default=0.02)
    free_samples: int = eqx.field(static=True, default=100)
    final_time_bounds: tuple[float, float] = eqx.field(static=True, default=(1e-3, 4.0))
    solver: AugmentedLagrangian = AugmentedLagrangian()
    converged_violation: float = eqx.field(static=True, default=1e-5)

    def __check_init__(self):
        _require_variant("formulation", self.formulation, AbstractFormulation, FORMULATIONS)
        _require_variant("objective", self.objective, AbstractOCPObjective, OBJECTIVES)
        if not isinstance(self.num_intervals, int) or self.num_intervals < 1:
            raise InputError(f"number of force intervals must be a positive integer, got {self.num_intervals!r}")
        if self.free_response_s < 0.02:
            raise InputError(f"free-response window must be >= 0.02 s, got {self.free_response_s}")

    # -- transcription -------------------------------------------------------------
    def _measure(self, head: THIM, states: Float[Array, "k 5"]) -> Float[Array, " k"]:
        return jax.vmap(lambda state: self.objective.measure_m(head, state))(states)

    def _free_map(self, case: ImpactCase) -> Float[Array, "m 5 5"]:
        return free_response_map(case.head, self.free_response_s, self.free_samples)

    def _trajectory(self, case: ImpactCase, force_N, final_time_s, free_map=None):
        states = simulate_zoh(case.head, case.speed_m_s, force_N, final_time_s)
        free_map = self._free_map(case) if free_map is None else free_map
        return states, free_map @ states[-1]

    def _objective_samples(self, case, states, free):
        """The objective where the formulation takes its max."""
        return self._measure(case.head, jnp.concatenate(self.formulation.sampled(states, free)))

    def evaluate_objective_m(self, case: ImpactCase, force_N, final_time_s) -> Float[Array, ""]:
        """The formulation's objective [m] for a given force history and ``t_f``."""
        states, free = self._trajectory(case, force_N, final_time_s)
        return jnp.max(jnp.abs(self._objective_samples(case, states, free)))

    def constant_force_objective_m(self, case: ImpactCase) -> Float[Array, ""]:
        """The objective [m] under ``F = M v0^2/(2D)`` held until the head stops."""
        force = jnp.full(self.num_intervals, case.constant_force_N)
        return self.evaluate_objective_m(case, force, case.stopping_time_s)

    def _unpack(self, case: ImpactCase, z):
        force = case.constant_force_N * z[: self.num_intervals]
        final_time = case.stopping_time_s * jnp.exp(z[self.num_intervals])
        return force, final_time

    def _constraints(self, case: ImpactCase, reference_m, free_map, force_N, final_time_s, bound):
        """Scaled ``(h, g)`` with ``h = 0``, ``g <= 0``; ``bound`` is the epigraph variable
        (objective over ``reference_m``)."""
        states, free = self._trajectory(case, force_N, final_time_s, free_map)
        head = case.head
        equalities = self.formulation.stopped_velocity_m_s(head, states[-1])[None] / case.speed_m_s
        stroke = jax.vmap(head.skull_position_m)(states[1:]) / case.stroke_m
        samples = self._objective_samples(case, states, free) / reference_m
        scaled_time = final_time_s / case.stopping_time_s
        low, high = self.final_time_bounds
        scaled_force = force_N / case.constant_force_N
        parts = [
            stroke - 1.0,
            -stroke,
            samples - bound,
            -samples - bound,
            jnp.stack([scaled_time - high, low - scaled_time]),
            *self.formulation.force_constraints(scaled_force),
        ]
        return equalities, jnp.concatenate(parts)

    def max_violation(self, case: ImpactCase, force_N, final_time_s) -> Float[Array, ""]:
        """Largest scaled constraint violation of a force history (epigraph at its value)."""
        reference = self.constant_force_objective_m(case)
        bound = self.evaluate_objective_m(case, force_N, final_time_s) / reference
        h, g = self._constraints(case, reference, self._free_map(case), force_N, final_time_s, bound)
        return jnp.maximum(jnp.max(jnp.abs(h)), jnp.max(jnp.maximum(g, 0.0)))

    # -- solving --------------------------------------------------------------------
    def solve(self, case: ImpactCase) -> OCPSolution:
        """Solve one case from the constant-force guess."""
        reference = self.constant_force_objective_m(case)
        free_map = self._free_map(case)
        z0 = jnp.concatenate([jnp.ones(self.num_intervals), jnp.array([0.0, 1.0])])
        result = self.solver.minimise(
            lambda z: z[-1],
            lambda z: self._constraints(case, reference, free_map, *self._unpack(case, z), z[-1]),
            z0,
        )
        return self.summarise(case, *self._unpack(case, result.z))

    def solve_batch(self, cases: ImpactCase) -> OCPSolution:
        """Solve cases stacked on a leading axis in one vmapped, jitted call. The
        objective enters as its linear row on each case's state (:meth:`linear_objective`),
        so every objective runs the same compiled program."""
        return _solve_batch(jax.vmap(self.linear_objective)(cases.head), cases)

    def linear_objective(self, head: THIM) -> "ForceOCP":
        """This problem with its objective as the :class:`~.ocp_variants.LinearObjective`
        it is on ``head``'s states: the same numbers, with the objective as data."""
        row = head.linear_row(lambda state: self.objective.measure_m(head, state))
        return eqx.tree_at(lambda problem: problem.objective, self, LinearObjective(row))

    def summarise(self, case: ImpactCase, force_N, final_time_s) -> OCPSolution:
        """Every reported quantity of a force history (shared with the CasADi reference)."""
        head = case.head
        states, free = self._trajectory(case, force_N, final_time_s)
        everything = jnp.concatenate([states, free])
        # THIM's bulk, the mass the neck holds, is its brain.
        brain_velocity = head.bulk_velocity_m_s(states[-1])
        brain_momentum = head.brain_mass_kg * brain_velocity / (head.total_mass_kg * case.speed_m_s)
        collapsed = final_time_s < COLLAPSED_FINAL_TIME_S
        spike = jnp.max(force_N) > FORCE_SPIKE_FACTOR * case.constant_force_N
        left = jnp.abs(brain_momentum) > LEFT_MOMENTUM_FRACTION
        num = self.num_intervals
        max_violation = self.max_violation(case, force_N, final_time_s)
        return OCPSolution(
            force_N=force_N,
            time_s=jnp.linspace(0.0, final_time_s, num + 1),
            states=states,
            free_time_s=final_time_s + self.free_response_s * jnp.arange(1, self.free_samples + 1) / self.free_samples,
            free_states=free,
            # The CasADi reference passes a float; the field is an array like every other.
            final_time_s=jnp.asarray(final_time_s, dtype=float),
            objective_m=jnp.max(jnp.abs(self._objective_samples(case, states, free))),
            max_relative_displacement_m=jnp.max(jnp.abs(jax.vmap(head.relative_displacement_m)(everything))),
            max_spring_deflection_m=jnp.max(jnp.abs(jax.vmap(head.spring_deflection_m)(everything))),
            creep_bound_m=head.creep_bound_m(case.speed_m_s),
            energy=energy_partition(head, states, force_N),
            constant_force_objective_m=self.constant_force_objective_m(case),
            max_violation=max_violation,
            converged=max_violation < self.converged_violation,
            brain_momentum_fraction=brain_momentum,
            final_time_collapsed=jnp.asarray(collapsed),
            force_spike=spike,
            degenerate=collapsed | spike | left,
        )


def _require_variant(what: str, value, kind: type, registry: dict) -> None:
    if not isinstance(value, kind):
        choices = ", ".join(f"{cls.__name__}()" for cls in registry.values())
        raise InputError(f"{what} must be one of {choices} (parse a name with {what.upper()}S[name]), got {value!r}")


@eqx.filter_jit
def _solve_batch(problems: ForceOCP, cases: ImpactCase) -> OCPSolution:
    """``problems``: one per case (only the objective's row differs)."""
    return eqx.filter_vmap(lambda problem, case: problem.solve(case))(problems, cases)
