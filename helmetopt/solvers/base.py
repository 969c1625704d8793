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

The scenarios (:func:`helmetopt.scenarios.impactor_solve.simulate_impact`) build the
observations and take any solver, with no dispatch on its type.
"""

import abc
from collections.abc import Callable

import equinox as eqx
from jaxtyping import Array, Bool, Float, PyTree


class ImpactSolution(eqx.Module):
    """One integration: the state at the horizon, the observations at
    :meth:`AbstractImpactSolver.sample_times_s` (leading axis: time) and whether the
    solver succeeded."""

    final_state: PyTree
    samples: PyTree
    succeeded: Bool[Array, ""]


class AbstractImpactSolver(eqx.Module):
    """Integrates a contact model (module docstring) from first contact, t = 0."""

    @abc.abstractmethod
    def sample_times_s(self) -> Float[Array, " t"]:
        """Times [s] of the observations :meth:`solve` returns."""

    @abc.abstractmethod
    def solve(self, model, y0: PyTree, observe: Callable[[PyTree, Array], PyTree]) -> ImpactSolution:
        """Integrate ``model`` from ``y0``; ``observe(y, forces_N)`` is a pytree of scalars
        of a state and the K contact forces there, sampled at :meth:`sample_times_s`.
        ``final_state`` is NaN in ``model.energy_accumulators`` where the solver does
        not integrate them."""
