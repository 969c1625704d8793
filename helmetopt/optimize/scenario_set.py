"""Named scenarios scored together: the main batch and the other protocols a design
faces (drop certification, random impacts, another test matrix), each scored from the
design itself.

The main scenario is the study's batch (:mod:`helmetopt.optimize.batches`); its metrics
keep their plain names (``hic15``). Every other scenario's metrics are named
``<scenario>.<metric>`` (``certification.severity_index``), so that one flat metrics
dict carries all of them, and an objective term or a constraint names the scenario it
reads by that prefix (:func:`split_name`). :class:`ScenarioBatch` evaluates the main
batch and the others in one call, inside the optimisation step's compiled program, so
that a protocol both an objective term and a constraint read is simulated once.
"""

import abc

import equinox as eqx
import numpy as np
from jaxtyping import Array

from ..models.pads.base import AbstractPad
from ..scenarios.certification import DropCertification, DropMetrics
from .batches import AbstractImpactBatch
from .liner_design import Design, drop_design
from .parameters import DamperDesign


def split_name(name: str) -> tuple[str | None, str]:
    """``"certification.severity_index"`` -> ``("certification", "severity_index")``; a
    plain name (the main scenario's) -> ``(None, name)``."""
    scenario, dot, rest = name.partition(".")
    return (scenario, rest) if dot else (None, name)


class AbstractScenario(eqx.Module):
    """A protocol that scores a design's dampers: ``evaluate(design)`` gives each metric
    per row (test or drop), for the design's locations."""

    @abc.abstractmethod
    def evaluate(self, design: Design) -> dict[str, Array]:
        """Each metric, one value per row."""

    @property
    @abc.abstractmethod
    def metric_names(self) -> tuple[str, ...]:
        """The keys of :meth:`evaluate`, known without simulating anything."""

    @abc.abstractmethod
    def num_rows(self, num_locations: int) -> int:
        """How many rows :meth:`evaluate` gives for a design of ``num_locations``."""

    @abc.abstractmethod
    def labels(self, location_names: tuple[str, ...]) -> list[str]:
        """One label per row, in order (``"A @ 5.47 m/s, rigid"``)."""

    @abc.abstractmethod
    def for_reporting(self) -> "AbstractScenario":
        """The same rows simulated as reported numbers are."""

    @abc.abstractmethod
    def reported(self, design: Design) -> dict[str, Array]:
        """:meth:`evaluate` as reports give it: :meth:`for_reporting`'s, compiled once
        per scenario's shapes."""


@eqx.filter_jit
def _evaluated(scenario: AbstractScenario, design: Design) -> dict[str, Array]:
    return scenario.evaluate(design)


def certification_metrics(certification: DropCertification, design: DamperDesign) -> DropMetrics:
    """Every certification drop of ``design`` (:meth:`DropCertification.evaluate`) on the
    reports' solver (:meth:`DropCertification.for_reporting`): the one compiled program
    of the constraint report and the certification report (a protocol is swapped to
    that solver before the compiled call, so both reach it with the same structure)."""
    return _certification_metrics(certification.for_reporting(), design)


@eqx.filter_jit
def _certification_metrics(certification: DropCertification, design: DamperDesign) -> DropMetrics:
    return certification.evaluate(design.pads, design.num_locations)


class ImpactScenario(AbstractScenario):
    """A batch of impacts on the design's locations (another test matrix, random
    impacts drawn over the main matrix's locations): its tests are scored as the main
    batch's are."""

    batch: AbstractImpactBatch

    def evaluate(self, design):
        return self.batch.evaluate_design(design)

    @property
    def metric_names(self):
        return self.batch.metric_names

    def num_rows(self, num_locations):
        return self.batch.num_tests

    def labels(self, location_names):
        index, speeds = np.asarray(self.batch.location_index), np.asarray(self.batch.speed_m_s)
        return [f"{location_names[i]} @ {v:.2f} m/s" for i, v in zip(index, speeds)]

    def for_reporting(self):
        return ImpactScenario(self.batch.for_reporting())

    def reported(self, design):
        return _evaluated(self.for_reporting(), design)


class CertificationScenario(AbstractScenario):
    """Drop certification (:class:`~helmetopt.scenarios.certification.DropCertification`:
    each head at each speed onto each location's damper, rows ordered head, location,
    speed). Its metrics are :class:`~helmetopt.scenarios.certification.DropMetrics`'
    fields. Its pass limits are constraints on them (``severity_index_max``): the
    protocol's own limits are not read here (they are the constraints', so that its
    report shares :func:`certification_metrics`' program with the certification
    report's protocol). ``share``: for a liner design, what each damper carries of the
    head (``A_e / A_engaged``): its rows are each region's damper carrying that share
    (:meth:`~helmetopt.optimize.liner_design.LinerDesign.drop_dampers`); None for a
    per-location design."""

    protocol: DropCertification
    share: Array | None = None

    def evaluate(self, design):
        dampers = drop_design(design, self.share)
        drops = self.protocol.evaluate(dampers.pads, dampers.num_locations)
        return {name: getattr(drops, name) for name in self.metric_names}

    @property
    def metric_names(self):
        return tuple(DropMetrics.__dataclass_fields__)

    def num_rows(self, num_locations):
        return self.protocol.num_drops(num_locations)

    def labels(self, location_names):
        return self.protocol.labels(location_names)

    def for_reporting(self):
        return CertificationScenario(self.protocol.for_reporting(), self.share)

    def reported(self, design):
        drops = certification_metrics(self.protocol, drop_design(design, self.share))
        return {name: getattr(drops, name) for name in self.metric_names}


class ScenarioSet(eqx.Module):
    """Named scenarios beside the main batch (name -> scenario; names are identifiers)."""

    scenarios: dict[str, AbstractScenario] = eqx.field(default_factory=dict)

    def evaluate(self, design: Design) -> dict[str, Array]:
        """Every scenario's metrics, named ``<scenario>.<metric>``."""
        return {
            f"{name}.{metric}": values
            for name, scenario in self.scenarios.items()
            for metric, values in scenario.evaluate(design).items()
        }

    @property
    def metric_names(self) -> tuple[str, ...]:
        scenarios = self.scenarios.items()
        return tuple(f"{name}.{metric}" for name, scenario in scenarios for metric in scenario.metric_names)

    def for_reporting(self) -> "ScenarioSet":
        return ScenarioSet({name: scenario.for_reporting() for name, scenario in self.scenarios.items()})


class ScenarioBatch(AbstractImpactBatch):
    """The main batch and the other named scenarios, as the optimiser evaluates them:
    every property is the main batch's (its tests are the rows of the plain-named
    metrics), and :meth:`evaluate_design` adds the others' ``<scenario>.<metric>``.

    ``joined``: the main batch's tests followed by those of the scenarios
    ``joined_rows`` names (``(name, first row, end row)``), simulated in one call, so
    that a scenario of the main matrix's rig (random impacts over its locations) adds
    rows to the compiled matrix, not a second matrix program; None: each apart."""

    main: AbstractImpactBatch
    others: ScenarioSet
    joined: AbstractImpactBatch | None = None
    joined_rows: tuple[tuple[str, int, int], ...] = eqx.field(static=True, default=())

    @property
    def location_index(self):
        return self.main.location_index

    @property
    def speed_m_s(self):
        return self.main.speed_m_s

    @property
    def location_names(self):
        return self.main.location_names

    @property
    def solver(self):
        return self.main.solver

    def evaluate(self, pads: AbstractPad) -> dict[str, Array]:
        return self.main.evaluate(pads)

    def evaluate_design(self, design: Design) -> dict[str, Array]:
        if self.joined is None:
            return self.main.evaluate_design(design) | self.others.evaluate(design)
        joined = self.joined.evaluate_design(design)
        metrics = {metric: values[: self.num_tests] for metric, values in joined.items()}
        for name, start, end in self.joined_rows:
            metrics |= {f"{name}.{metric}": values[start:end] for metric, values in joined.items()}
        apart = {name for name, _, _ in self.joined_rows}
        rest = ScenarioSet({name: s for name, s in self.others.scenarios.items() if name not in apart})
        return metrics | rest.evaluate(design)

    @property
    def metric_names(self):
        return (*self.main.metric_names, *self.others.metric_names)

    def for_reporting(self):
        return ScenarioBatch(self.main.for_reporting(), self.others.for_reporting())

    def impact_energy_J(self):
        return self.main.impact_energy_J()


def scenario_metric_names(batch: AbstractImpactBatch, scenario: str | None) -> tuple[str, ...]:
    """The metric names of ``scenario`` (None: the main one) in ``batch``, unprefixed."""
    return tuple(metric for prefix, metric in map(split_name, batch.metric_names) if prefix == scenario)


def scenario_names(batch: AbstractImpactBatch) -> tuple[str, ...]:
    """The named scenarios beside ``batch``'s main one (none for a plain batch)."""
    return tuple(batch.others.scenarios) if isinstance(batch, ScenarioBatch) else ()


def with_prefix(scenario: str | None, name: str) -> str:
    return name if scenario is None else f"{scenario}.{name}"
