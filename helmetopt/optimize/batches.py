"""Batches of impacts that score a design: each returns per-test metric arrays.

The objective layer only sees ``evaluate(pads) -> {metric name: array [T]}``, so the
drop scenario (one location, several speeds) and the 24-test NFL matrix plug in alike.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._smooth import smooth_max
from .._validate import InputError, require_choice, require_positive
from ..constants import AP_SKULL_MASS_KG, IMPACT_MODELS, LR_SKULL_MASS_KG, PAPER_SPEEDS_M_S
from ..metrics.risk import RISK_FUNCTIONS, combined_metric
from ..models.head import THIM, AbstractHead
from ..models.pads.base import AbstractPad
from ..scenarios.drop import TRAINING_DROP_SETTINGS, DropImpact, DropTrajectory, summarise
from ..scenarios.impact_models import AbstractMatrixModel, Matrix3DModel, matrix_model
from ..scenarios.impactor3d_liner import Liner3DModel
from ..scenarios.matrix import MatrixMetrics, MatrixSolver, TestMatrix
from ..solvers import AbstractImpactSolver
from .liner_design import LinerDesign


class AbstractImpactBatch(eqx.Module):
    """T impacts at L locations; test ``t`` hits location ``location_index[t]``."""

    location_index: eqx.AbstractVar[Int[Array, " t"]]
    speed_m_s: eqx.AbstractVar[Float[Array, " t"]]
    location_names: eqx.AbstractVar[tuple[str, ...]]
    solver: eqx.AbstractVar[AbstractImpactSolver]
    """The solver behind :meth:`evaluate`; its ``record()`` is what outputs report."""

    @abc.abstractmethod
    def evaluate(self, pads: AbstractPad) -> dict[str, Float[Array, " t"]]:
        """Per-test metrics for pads stacked along a leading test axis [T]."""

    def evaluate_design(self, design) -> dict[str, Array]:
        """:meth:`evaluate` of a :class:`~helmetopt.optimize.parameters.DamperDesign`'s
        pads at the tests' locations (what the optimisation step calls; a batch that
        scores more than its tests, :class:`~helmetopt.optimize.scenario_set.ScenarioBatch`,
        adds those)."""
        return self.evaluate(design.pads(self.location_index))

    @property
    @abc.abstractmethod
    def metric_names(self) -> tuple[str, ...]:
        """The keys of :meth:`evaluate`'s result, known without simulating anything (so
        that an objective term on a metric the batch lacks is refused before a slow
        trace: :meth:`~helmetopt.optimize.objectives.DesignObjective.require_computable`)."""

    @abc.abstractmethod
    def for_reporting(self) -> "AbstractImpactBatch":
        """The same impacts simulated as reported numbers are (``helmetopt evaluate``)."""

    @property
    def num_tests(self) -> int:
        return self.speed_m_s.shape[0]

    def stroke_limits_m(self, max_stroke_m) -> np.ndarray:
        """The stroke [m] each test's ``stroke_used_m`` may reach, for a design of these
        per-location strokes ``max_stroke_m`` (the result checks': the test's location's)."""
        return np.asarray(max_stroke_m)[np.asarray(self.location_index)]

    @abc.abstractmethod
    def impact_energy_J(self) -> np.ndarray:
        """Each test's kinetic energy at first contact [J]: the most its pad can absorb
        (:func:`helmetopt.scenarios.result_checks.result_problems` bounds the stroke by it)."""


class DropBatch(AbstractImpactBatch):
    """A head dropped at each speed onto the pad of one location (rigid wall behind).

    Metrics: ``peak_force_N`` and its smooth stand-in ``smooth_peak_force_N``, ``hic15``
    (exact; the ``hic15`` objective term trains on it), ``max_relative_displacement_m``
    and ``smooth_...`` (THIM), ``stroke_used_m``, ``bottomed_out``, ``solver_succeeded``.
    ``peak_sharpness`` sets the smooth peak's temperature (see
    :func:`~helmetopt._smooth.smooth_max`); ``num_samples``, ``rtol`` and ``atol`` are the
    drop simulation's (see :class:`~helmetopt.scenarios.drop.DropImpact`; ``solver`` is
    the adaptive solver they and the training step limit make).
    """

    head: AbstractHead
    speed_m_s: Float[Array, " t"]
    location_index: Int[Array, " t"]
    location_names: tuple[str, ...] = eqx.field(static=True)
    num_samples: int = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    peak_sharpness: Float[Array, ""]
    solver: AbstractImpactSolver

    def __init__(
        self,
        head,
        speeds_m_s=PAPER_SPEEDS_M_S,
        num_samples=TRAINING_DROP_SETTINGS.num_samples,
        rtol=TRAINING_DROP_SETTINGS.rtol,
        atol=TRAINING_DROP_SETTINGS.atol,
        peak_sharpness=200.0,
    ):
        self.head = head
        self.speed_m_s = jnp.asarray(speeds_m_s, dtype=float)
        if self.speed_m_s.ndim != 1 or self.speed_m_s.shape[0] == 0:
            shape = list(self.speed_m_s.shape)
            raise InputError(f"DropBatch needs one or more speeds [m/s] in a list, got shape {shape}")
        require_positive("DropBatch speeds_m_s [m/s]", self.speed_m_s)
        self.location_index = jnp.zeros(self.speed_m_s.shape, dtype=int)
        self.location_names = ("drop",)
        self.num_samples = num_samples
        self.rtol = rtol
        self.atol = atol
        self.solver = TRAINING_DROP_SETTINGS._replace(num_samples=num_samples, rtol=rtol, atol=atol).solver()
        # An array, not static: a sharpness continuation reuses the compiled step.
        self.peak_sharpness = jnp.asarray(peak_sharpness, dtype=float)

    def _impact(self, pad: AbstractPad) -> DropImpact:
        # The optimiser's metrics never read the rebound (see DropImpact.solve_rebound).
        return DropImpact(self.head, pad, solver=self.solver, solve_rebound=False)

    def trajectories(self, pads: AbstractPad) -> DropTrajectory:
        """Full drop trajectories per test (for plots), stacked along the test axis."""
        return jax.vmap(lambda pad, speed: self._impact(pad).simulate(speed))(pads, self.speed_m_s)

    def evaluate(self, pads):
        return jax.vmap(lambda t: _drop_metrics(t, self.peak_sharpness))(self.trajectories(pads))

    @property
    def metric_names(self):
        return tuple(_DROP_METRICS)

    def for_reporting(self):
        return self  # one adaptive solver, at the configured tolerances

    def impact_energy_J(self):
        return 0.5 * float(self.head.total_mass_kg) * np.asarray(self.speed_m_s) ** 2


_DROP_METRICS = {
    "peak_force_N": lambda summary, trajectory, sharpness: summary.peak_force_N,
    "smooth_peak_force_N": lambda summary, trajectory, sharpness: smooth_max(trajectory.force_N, sharpness),
    "hic15": lambda summary, trajectory, sharpness: summary.hic15,
    "max_relative_displacement_m": lambda summary, trajectory, sharpness: summary.max_relative_displacement_m,
    "smooth_max_relative_displacement_m": (
        lambda summary, trajectory, sharpness: summary.smooth_max_relative_displacement_m
    ),
    "stroke_used_m": lambda summary, trajectory, sharpness: summary.stroke_used_m,
    "bottomed_out": lambda summary, trajectory, sharpness: summary.bottomed_out,
    "solver_succeeded": lambda summary, trajectory, sharpness: summary.solver_succeeded & summary.impact_ended,
}
"""A drop batch's metrics: name -> its value from the drop's summary, trajectory and
smooth-peak sharpness."""


def _drop_metrics(trajectory: DropTrajectory, peak_sharpness: Float[Array, ""]) -> dict[str, Float[Array, ""]]:
    summary = summarise(trajectory)
    return {name: metric(summary, trajectory, peak_sharpness) for name, metric in _DROP_METRICS.items()}


class MatrixBatch(AbstractImpactBatch):
    """The NFL linear-impactor matrix (24 tests; :mod:`helmetopt.scenarios.matrix`),
    simulated by the impactor model ``model`` (:data:`~helmetopt.constants.IMPACT_MODELS`:
    the planar screening model, or the 3-D model with the design's dampers on the liner
    elements of their regions in the liquid helmet's shell;
    :mod:`helmetopt.scenarios.impact_models`), or a liner's 3-D model
    (:class:`~helmetopt.scenarios.impactor3d_liner.Liner3DModel`), which scores a
    :class:`~helmetopt.optimize.liner_design.LinerDesign`: its dampers on every row's
    liner (:meth:`evaluate_design`).

    Metrics: every :class:`~helmetopt.scenarios.matrix.MatrixMetrics` field, plus per
    test the Combined Metric term ``alpha/4127 + omega/38 + HIC15/208`` (paper eq. 8; its
    mean over the tests is CM) and the concussion risk under ``risk_function`` (a key of
    :data:`~helmetopt.metrics.risk.RISK_FUNCTIONS`), each exact and ``smooth_`` (built
    from the smooth peaks, for gradients). ``solver``: the matrix's integrator (None: the
    model's training solver, :data:`~helmetopt.scenarios.matrix.BATCH_SOLVER` for the
    planar model, whose :meth:`for_reporting` swaps in ``REPORTING_SOLVER``, which
    ``helmetopt evaluate`` uses; the 3-D model trains and reports with one solver,
    :data:`~helmetopt.scenarios.impactor3d_score.SOLVER_3D` by default).
    """

    matrix: TestMatrix
    risk_function: str = eqx.field(static=True)
    solver: MatrixSolver
    impactor: AbstractMatrixModel

    def __init__(
        self,
        matrix: TestMatrix,
        risk_function: str = "rowson2012_rotational",
        solver: MatrixSolver | None = None,
        model: str | AbstractMatrixModel = IMPACT_MODELS[0],
    ):
        require_choice("risk function", risk_function, RISK_FUNCTIONS)
        self.matrix = matrix
        self.risk_function = risk_function
        self.impactor = model if isinstance(model, AbstractMatrixModel) else matrix_model(model, matrix)
        self.solver = self.impactor.training_solver if solver is None else solver

    @property
    def model(self) -> str:
        """The impactor model's name."""
        return self.impactor.name

    def on(self, matrix: TestMatrix) -> "MatrixBatch":
        """The same model, risk function and solver on another matrix (random impacts)."""
        return MatrixBatch(matrix, self.risk_function, self.solver, self.impactor.on(matrix, self.matrix))

    @property
    def location_index(self):
        return self.matrix.location_index

    @property
    def speed_m_s(self):
        return self.matrix.speed_m_s

    @property
    def location_names(self):
        return self.matrix.location_names

    def for_reporting(self):
        reporting = self.impactor.reporting_solver(self.solver)
        if reporting is self.solver:
            return self
        return MatrixBatch(self.matrix, self.risk_function, reporting, self.impactor)

    def impact_energy_J(self):
        return self.matrix.impact_energy_J()

    def stroke_limits_m(self, max_stroke_m):
        if self.model == "planar":
            return super().stroke_limits_m(max_stroke_m)
        # The 3-D model's stroke is the deepest liner element's, whose pad may be
        # another region's: the longest stroke of any location.
        return np.full(self.num_tests, float(np.max(np.asarray(max_stroke_m))))

    def evaluate(self, pads):
        return self._scored(self.impactor.evaluate(self.matrix, pads, self.solver))

    def evaluate_design(self, design):
        impactor = self.impactor
        if isinstance(impactor, Liner3DModel) != isinstance(design, LinerDesign):
            raise InputError(
                "a liner design is scored by a liner's batch (MatrixBatch with a Liner3DModel, as build_problem "
                "makes it for [design] liner = true), a per-location design by a per-test one"
            )
        if isinstance(design, LinerDesign):  # every row loads whichever of the liner's dampers it presses
            return self._scored(impactor.evaluate_dampers(self.matrix, design.pads(), self.solver))
        if isinstance(impactor, Matrix3DModel) and not impactor.every_location:  # random impacts: pads per location
            pads = design.pads(jnp.arange(len(self.location_names)))
            return self._scored(impactor.evaluate_locations(self.matrix, pads, self.solver))
        return super().evaluate_design(design)

    def _scored(self, metrics: MatrixMetrics) -> dict[str, Array]:
        """The metrics by name, with the Combined Metric and risk terms (class docstring)."""
        exact = {name: getattr(metrics, name) for name in MatrixMetrics.__dataclass_fields__}
        exact |= {alias: getattr(metrics, name) for alias, name in _MATRIX_ALIASES.items()}
        smooth = exact | {
            "peak_angular_accel_rad_s2": metrics.smooth_peak_angular_accel_rad_s2,
            "hic15": metrics.smooth_hic15,
        }
        risk = RISK_FUNCTIONS[self.risk_function]
        for prefix, values in zip(_MATRIX_SCORE_PREFIXES, (exact, smooth)):
            exact[prefix + "combined_metric"] = jax.vmap(combined_metric)(
                values["peak_angular_accel_rad_s2"], values["peak_angular_velocity_rad_s"], values["hic15"]
            )
            exact[prefix + "concussion_risk"] = risk.probability(values)
        return exact

    @property
    def metric_names(self):
        scores = [prefix + name for prefix in _MATRIX_SCORE_PREFIXES for name in ("combined_metric", "concussion_risk")]
        return (*MatrixMetrics.__dataclass_fields__, *_MATRIX_ALIASES, *scores)


_MATRIX_ALIASES = {"peak_force_N": "peak_contact_force_N"}
"""Matrix metrics also given under the drop batch's name (for the force ceiling)."""

_MATRIX_SCORE_PREFIXES = ("", "smooth_")
"""The per-test Combined Metric and concussion risk, from the exact and the smooth peaks."""


def force_stroke_drop(batch, scenario) -> tuple[DropBatch, str]:
    """The drop behind force_stroke.png and the head it uses, in words: the drop
    scenario itself, or for the matrix the THIM A-P head (0.45 + 4.09 = 4.54 kg, the
    mass the matrix's designs are sized for) at the matrix's speeds. The matrix's own
    impacts are not a head on a wall: their force-stroke curve mixes in the rig."""
    drop = (
        batch
        if isinstance(batch, DropBatch)
        else DropBatch(THIM.anterior_posterior(), np.unique(np.asarray(batch.speed_m_s)))
    )
    head = drop.head
    sizing = "" if isinstance(batch, DropBatch) else f", the {scenario.kind} design's sizing head"
    if isinstance(head, THIM):
        skull = float(head.skull_mass_kg)
        side = {AP_SKULL_MASS_KG: "A-P ", LR_SKULL_MASS_KG: "L-R "}.get(skull, "")
        return drop, (
            f"THIM {side}head ({skull:g} + {float(head.brain_mass_kg):g} = {float(head.total_mass_kg):.3g} kg{sizing})"
        )
    return drop, f"rigid head ({float(head.total_mass_kg):.3g} kg{sizing})"
