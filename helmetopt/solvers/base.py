"""The impact-solver contract: what every integrator of an impact model provides.

Like diffrax's ``AbstractSolver``, :class:`AbstractImpactSolver` fixes the interface and
its subclasses are final. A solver integrates a *contact model*, any object with

- ``vector_field(t, y, args)``: the full time derivative of the state pytree ``y``;
- ``dynamics(y, forces)``: the same derivative under given contact forces, linear in
  the mechanical state and in the forces;
- ``contact_strokes_m(y)``, ``contact_rates_m_s(y)``: the K contacts' strokes and rates
  (linear in ``y``), and ``contact_forces_N(strokes, rates)``: their K forces, contact
  k's depending on its own stroke and rate only;
- ``energy_accumulators(y)``: the leaves of ``y`` that integrate a nonlinear power (the
  running energies), which a solver of the linear part cannot integrate.

Every scenario hands its model to a solver through this contract, with no dispatch on
the solver's type: the impactor (:func:`helmetopt.scenarios.impactor_solve.simulate_impact`,
:meth:`solve`), the batch drop (:mod:`helmetopt.scenarios.drop_fast`, :meth:`peaks` and
:meth:`batch_peaks`) and the reference drop and the pad drop
(:class:`helmetopt.scenarios.drop.DropImpact`, which stops at events and reads a dense
solution, so it takes the adaptive part of the contract,
:class:`AbstractAdaptiveImpactSolver`). :meth:`record` is what JSON outputs report as
``"solver"``; invalid settings are refused when a solver is built (``__check_init__``).

Why this contract and not a diffrax-like step contract (``init``/``step`` under one
shared loop): the fixed-step solver's speed comes from owning its whole loop (one scan
over every step, the batch of drops on the last axis, the peaks carried in the scan), and
the adaptive drop's events and dense output are diffrax's own; a shared stepping loop
would have to re-implement one or slow the other, and change the numbers.
"""

import abc
import dataclasses
from collections.abc import Callable

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Bool, Float, PyTree

from .._validate import InputError


class ImpactSolution(eqx.Module):
    """One integration: the state at the horizon, the observations at
    :meth:`AbstractImpactSolver.sample_times_s` (leading axis: time), each observed
    scalar's maximum over the solver's resolution (every step for a fixed-step solver,
    the samples for an adaptive one), whether the solver succeeded and its Newton
    residual [-]: the largest last Newton update of an implicit stage's contact forces
    over the run, relative to the run's largest contact force (0 for a solver with no
    Newton iterations; the result checks refuse a run whose residual shows the stages
    unconverged, :mod:`helmetopt.scenarios.result_checks`)."""

    final_state: PyTree
    samples: PyTree
    maxima: PyTree
    succeeded: Bool[Array, "*batch"]
    newton_residual: Float[Array, "*batch"]


class ImpactPeaks(eqx.Module):
    """One integration's peaks: the state at the horizon, the maximum of each observed
    scalar over the solver's resolution (:meth:`AbstractImpactSolver.peaks`) and whether
    the solver succeeded, and its Newton residual (as :class:`ImpactSolution`'s). For a
    batch every leaf leads with the batch axis."""

    final_state: PyTree
    maxima: PyTree
    succeeded: Bool[Array, "*batch"]
    newton_residual: Float[Array, "*batch"]


Observe = Callable[[PyTree, Float[Array, " k"]], PyTree]
"""``observe(y, forces_N)``: a pytree of scalars of a state and the K contact forces there."""
ObserveWithRate = Callable[[PyTree, PyTree, Float[Array, " k"]], PyTree]
"""``observe(y, dy_dt, forces_N)``: a pytree of scalars of a state, its time derivative
(the model's ``vector_field`` there) and the K contact forces there."""


def require_count(name: str, value: int, minimum: int = 1) -> None:
    """Refuse a solver's count setting (steps, samples, iterations) that is not a whole
    number of at least ``minimum``: :class:`InputError` naming it (exit 2 in the CLI)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be a whole number >= {minimum}, got {value!r}")


class AbstractImpactSolver(eqx.Module):
    """Integrates a contact model (module docstring) from first contact, t = 0, over the
    solver's own horizon. ``scheme`` names the method for people reading a record.
    Every setting is a static field (a Python scalar), so :meth:`record` is complete."""

    scheme: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def sample_times_s(self) -> Float[Array | np.ndarray, " t"]:
        """Times [s] of the observations :meth:`solve` returns."""

    @abc.abstractmethod
    def solve(self, model, y0: PyTree, observe: Observe) -> ImpactSolution:
        """Integrate ``model`` from ``y0``; ``observe(y, forces_N)`` is sampled at
        :meth:`sample_times_s`. ``final_state`` is NaN in ``model.energy_accumulators``
        where the solver does not integrate them."""

    def record(self) -> dict:
        """What produced a number: the ``"solver"`` record of every JSON output that
        reports simulated metrics. ``name`` (the class), ``scheme``, ``step_s`` (the
        fixed step [s]; null for an adaptive solver, which gives its tolerances
        instead) and every setting under its field's name, so that
        :func:`~helmetopt.solvers.solver_from_record` rebuilds the solver. Every value
        is a JSON scalar."""
        settings = {field.name: getattr(self, field.name) for field in dataclasses.fields(self)}
        return {"name": type(self).__name__, "scheme": self.scheme, "step_s": settings.get("step_s"), **settings}

    def solve_with_rates(self, model, y0: PyTree, observe: ObserveWithRate) -> ImpactSolution:
        """:meth:`solve` with ``observe(y, dy_dt, forces_N)`` given the state's time
        derivative too (accelerations are rates of the state). This default evaluates
        ``model.vector_field`` at each observed state; a solver that holds the
        derivative at the samples overrides it, so that the observation does not trace
        and compile the right-hand side a second time."""
        return self.solve(model, y0, lambda y, forces: observe(y, model.vector_field(0.0, y, None), forces))

    def peaks(self, model, y0: PyTree, observe: Observe) -> ImpactPeaks:
        """The maximum of each scalar of ``observe`` over the integration.

        This default is :meth:`solve`'s ``maxima``; a solver that can keep them without
        storing the steps overrides it."""
        solution = self.solve(model, y0, observe)
        return ImpactPeaks(
            final_state=solution.final_state,
            maxima=solution.maxima,
            succeeded=solution.succeeded,
            newton_residual=solution.newton_residual,
        )

    def batch_peaks(self, model, y0: PyTree, observe: Observe) -> ImpactPeaks:
        """:meth:`peaks` of a batch of initial states sharing ``model`` (every leaf of
        ``y0`` and of the result leads with the batch axis). This default vmaps
        :meth:`peaks`; a solver with a faster layout for a shared model overrides it."""
        return jax.vmap(lambda y: self.peaks(model, y, observe))(y0)


class ImpactSegment(eqx.Module):
    """One solve of an adaptive solver over ``[t0, t1]``, or up to a stop event: its
    end time [s] and state, whether it succeeded (reached ``t1`` or stopped) and whether
    it stopped, and the dense solution (:meth:`state_at`)."""

    end_time_s: Float[Array, ""]
    final_state: PyTree
    succeeded: Bool[Array, ""]
    stopped: Bool[Array, ""]
    dense: PyTree

    def state_at(self, t_s: Float[Array, ""]) -> PyTree:
        """The state at ``t_s`` [s] in the segment, by the solver's dense interpolation
        (differentiable in ``t_s`` and in the model)."""
        return self.dense.evaluate(t_s)


class AbstractAdaptiveImpactSolver(AbstractImpactSolver):
    """An error-controlled solver: besides the fixed-horizon contract it solves a segment
    that ends at a stop event and gives a dense solution (:meth:`solve_segment`), which
    a scenario with a data-dependent horizon needs (the drop stops when the head does).

    Its output is ``num_samples`` uniform samples from ``first_sample_s`` [s] to the
    horizon ``duration_s`` [s]; a scenario that stops at an event samples up to its own
    end instead, with the horizon as the longest it may run."""

    duration_s: eqx.AbstractVar[float]
    num_samples: eqx.AbstractVar[int]
    first_sample_s: eqx.AbstractVar[float]
    rtol: eqx.AbstractVar[float]
    atol: eqx.AbstractVar[float]
    max_steps: eqx.AbstractVar[int]

    @abc.abstractmethod
    def solve_segment(
        self,
        model,
        y0: PyTree,
        t0_s: Float[Array, ""] | float,
        t1_s: Float[Array, ""] | float,
        stop: Callable[[PyTree], Float[Array, ""]] | None = None,
    ) -> ImpactSegment:
        """Integrate ``model.vector_field`` from ``y0`` at ``t0_s`` to ``t1_s`` [s], or
        until ``stop(y)`` falls through zero (located to the solver's tolerance)."""
