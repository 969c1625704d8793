"""The force OCP's formulations and objectives, as typed objects (diffrax style).

A formulation says which velocity must vanish at ``t_f``, over which samples the max is
taken and which bounds hold the force; an objective says which brain-skull quantity the
max is of. :class:`~helmetopt.optimize.ocp.ForceOCP` and the CasADi reference call their
methods and never branch on a name. Names are parsed once, where a person typed them
(the CLI, a benchmark's list), through :data:`FORMULATIONS` and :data:`OBJECTIVES`.
"""

import abc
from typing import ClassVar

import equinox as eqx
from jaxtyping import Array, Float

from .._validate import require_positive
from ..models.head import THIM


class AbstractOCPObjective(eqx.Module):
    """The quantity [m] whose largest magnitude the OCP minimises."""

    name: ClassVar[str]

    @abc.abstractmethod
    def measure_m(self, head: THIM, state: Float[Array, " 5"]) -> Float[Array, ""]:
        """The quantity [m] at one head state; linear in the state."""


class Delta(AbstractOCPObjective):
    """``x_b - x_s`` [m], the paper's brain-skull displacement. Bounded below by the
    creep offset ``M_b v0 / (c1 + c2)`` for every force that stops the head, so its
    optimum value is well defined but its force profile is not."""

    name: ClassVar[str] = "delta"

    def measure_m(self, head, state):
        return head.relative_displacement_m(state)


class Elastic(AbstractOCPObjective):
    """``x_1 - x_s`` [m], the deflection of the skull-brain spring: the part of the
    motion that the force's shape controls, with a well-defined optimal profile."""

    name: ClassVar[str] = "elastic"

    def measure_m(self, head, state):
        return head.spring_deflection_m(state)


class LinearObjective(AbstractOCPObjective):
    """An objective given by its coefficients ``row`` [m per state unit] on the head's
    state, ``row @ state`` (:meth:`THIM.linear_row` of :class:`Delta`'s or
    :class:`Elastic`'s quantity): array data, not a class, so that one compiled solver
    serves every objective (:meth:`~helmetopt.optimize.ocp.ForceOCP.solve_batch`).
    ``row`` leads with the cases of a batch outside a vmap."""

    name: ClassVar[str] = "linear"
    row: Float[Array, "*cases 5"]

    def measure_m(self, head, state):
        return self.row @ state


class AbstractFormulation(eqx.Module):
    """How the impact ends and where the objective's max is taken."""

    name: ClassVar[str]

    @abc.abstractmethod
    def stopped_velocity_m_s(self, head: THIM, state: Float[Array, " 5"]) -> Float[Array, ""]:
        """The velocity [m/s] that must be zero at ``t_f``; linear in the state."""

    @abc.abstractmethod
    def sampled(self, nodes, free) -> tuple:
        """The groups of samples the max is taken over, from the samples at the impact
        nodes and in the force-free window after ``t_f`` (arrays or symbolic columns)."""

    @abc.abstractmethod
    def force_constraints(self, scaled_force) -> list:
        """Constraints ``g <= 0`` on the force over its constant-force value ``M v0^2/(2D)``."""


class Paper(AbstractFormulation):
    """The paper's statement: the skull's velocity is zero at ``t_f``, the max is taken
    over ``[0, t_f]`` only, the force is only non-negative. Ill-posed: an impulsive force
    stops the light skull in well under a millisecond while the brain keeps its momentum,
    and the peak comes after ``t_f``, where nothing constrains it."""

    name: ClassVar[str] = "paper"

    def stopped_velocity_m_s(self, head, state):
        return head.skull_velocity_m_s(state)

    def sampled(self, nodes, free):
        return (nodes,)

    def force_constraints(self, scaled_force):
        return [-scaled_force]


class WellPosed(AbstractFormulation):
    """The head's centre-of-mass velocity is zero at ``t_f`` (all momentum absorbed), the
    max is taken over ``t_f`` plus the free window, and ``0 <= F <= force_limit_factor
    M v0^2 / (2 D)``. The cap is a pad-design bound: without it a ``delta``-optimal
    profile may stop the head with an arbitrarily sharp spike (the value is force-shape
    independent at the creep bound), which no crushable or fluid pad delivers and the
    ZOH grid cannot resolve."""

    name: ClassVar[str] = "wellposed"
    force_limit_factor: float = eqx.field(static=True, default=3.0)

    def __check_init__(self):
        require_positive("force limit factor", self.force_limit_factor)

    def stopped_velocity_m_s(self, head, state):
        return head.centre_of_mass_velocity_m_s(state)

    def sampled(self, nodes, free):
        return (nodes, free)

    def force_constraints(self, scaled_force):
        return [-scaled_force, scaled_force - self.force_limit_factor]


FORMULATIONS: dict[str, type[AbstractFormulation]] = {cls.name: cls for cls in (Paper, WellPosed)}
"""Formulation name (the CLI's ``--formulation``, result files) -> class."""

OBJECTIVES: dict[str, type[AbstractOCPObjective]] = {cls.name: cls for cls in (Delta, Elastic)}
"""Objective name (the CLI's ``--objective``, result files) -> class."""
