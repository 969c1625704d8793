"""The impactor models behind one contract (docs/model.md section 16.7).

Two models simulate the NFL linear-impactor matrix:

- ``"planar"``: the reduced-order planar model (docs/model.md sections 2-5), a fast
  screening model (fixed-step solver, the optimiser's default);
- ``"3d"``: the 3-D model of rigid bodies and a liner of pad elements
  (:mod:`helmetopt.scenarios.impactor3d`; adaptive Tsit5 forward, fixed-step RK4 in
  the optimiser: ``TRAINING_SOLVER_3D``).

The contract: a model maps a test matrix and its per-test pads (leading axis
``n_tests``, as :func:`~helmetopt.scenarios.helmets.helmet_pads` or a design file
gives them) to a :class:`~helmetopt.scenarios.matrix.MatrixMetrics` of the same tests,
the same metrics in the same units (the ``smooth_*`` stand-ins included), which
:func:`~helmetopt.scenarios.scoring.score_helmet` scores alike. The planar reduction
test (tests/test_impactor3d.py) ties them: the 3-D model, set up as the planar one,
gives its peaks within 1 %.

:func:`matrix_model` builds a model for a matrix once (the 3-D model's geometry is
NumPy, made on the host), so that its :meth:`~AbstractMatrixModel.evaluate` can run
inside a trace with traced pads (the optimiser's step: ``MatrixBatch``).
"""

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._validate import InputError
from ..constants import IMPACT_MODELS
from ..models.pads.base import AbstractPad
from ..solvers import AbstractImpactSolver
from .impactor3d import Impactor3D
from .impactor3d_build import (
    element_share,
    first_tests,
    impactors3d_for_matrix,
    load_impactor3d_data,
    nearest_location,
    pads_on_elements,
)
from .impactor3d_score import TRAINING_SOLVER_3D, score_impacts3d
from .matrix import BATCH_SOLVER, REPORTING_SOLVER, MatrixMetrics, TestMatrix, evaluate_matrix

DESIGN_SHELL = "liquid"
"""The shell a fluid-damper design is simulated in by the 3-D model (the paper's liquid
helmet: its mass from the paper's table), wherever a design file or the optimiser
scores one."""


class AbstractMatrixModel(eqx.Module):
    """An impactor model prepared for one test matrix: :meth:`evaluate` gives every
    test's :class:`MatrixMetrics` for per-test pads, which may be traced."""

    name: ClassVar[str]
    training_solver: ClassVar[AbstractImpactSolver]
    """The solver the optimiser trains with by default."""

    @abc.abstractmethod
    def evaluate(self, matrix: TestMatrix, pads: AbstractPad, solver: AbstractImpactSolver) -> MatrixMetrics:
        """Every test of ``matrix`` (the one the model was prepared for) with ``pads``."""

    @abc.abstractmethod
    def on(self, matrix: TestMatrix, layout: TestMatrix) -> "AbstractMatrixModel":
        """The model prepared for ``matrix``, impacts on the locations of ``layout`` (the
        matrix this model was prepared for): random impacts over its locations."""

    @abc.abstractmethod
    def reporting_solver(self, solver: AbstractImpactSolver) -> AbstractImpactSolver:
        """The solver that reported numbers (``helmetopt evaluate``) use, for a model
        trained with ``solver``."""


class PlanarMatrixModel(AbstractMatrixModel):
    """The planar model (:func:`~helmetopt.scenarios.matrix.evaluate_matrix`): trains on
    the fixed-step batch solver, reports with the reporting solver."""

    name: ClassVar[str] = "planar"
    training_solver: ClassVar[AbstractImpactSolver] = BATCH_SOLVER

    def evaluate(self, matrix, pads, solver):
        return evaluate_matrix(matrix, pads, solver)

    def reporting_solver(self, solver):
        return REPORTING_SOLVER

    def on(self, matrix, layout):
        return self


def require_3d_geometry(matrix: TestMatrix, data: dict, instead: str = "or the planar model (--model planar)") -> None:
    """:class:`InputError` if a location of ``matrix`` has no 3-D strike geometry (the 3-D
    impactor file's locations); ``instead`` completes the line's advice."""
    known = [row["name"] for row in data["location"]]
    unknown = [name for name in matrix.location_names if name not in known]
    if unknown:
        raise InputError(
            f"location {unknown[0]!r} has no 3-D strike geometry (known: {', '.join(known)}); use those names {instead}"
        )


class Matrix3DModel(AbstractMatrixModel):
    """The 3-D model of every test of a matrix, built once: ``models`` (one
    :class:`~helmetopt.scenarios.impactor3d.Impactor3D` per test, array leaves leading
    with the test) in the shell ``helmet``. :meth:`evaluate` puts per-test pads on the
    liner elements (element ``e`` takes the pad of test ``element_rows[e]``, the first
    test of its region's location, at ``element_share`` of it:
    :func:`~helmetopt.scenarios.impactor3d_build.liner_pads_from_tests`);
    :meth:`evaluate_locations` takes one pad per location instead (element ``e`` that of
    location ``element_locations[e]``), for tests that miss some locations (random
    impacts). Trains and reports with one solver
    (:data:`~helmetopt.scenarios.impactor3d_score.TRAINING_SOLVER_3D` by default, the
    fixed-step RK4 whose gradient matches central differences; the adaptive
    ``SOLVER_3D``'s does not through the liner's end stop): as accurate as the
    adaptive forward, so there is no cheaper training grid to cover."""

    name: ClassVar[str] = "3d"
    training_solver: ClassVar[AbstractImpactSolver] = TRAINING_SOLVER_3D
    helmet: str = eqx.field(static=True)
    models: Impactor3D
    element_locations: tuple[int, ...] = eqx.field(static=True)
    element_rows: Int[Array, " e"]
    element_share: Float[Array, ""]
    every_location: bool = eqx.field(static=True)
    """Whether every location has a test (else only :meth:`evaluate_locations` applies)."""

    @classmethod
    def build(cls, matrix: TestMatrix, helmet: str = DESIGN_SHELL, layout: TestMatrix | None = None) -> "Matrix3DModel":
        """The model of ``matrix``'s tests in ``helmet``'s shell, each location's ram
        direction and liner region from ``layout``'s tests (default ``matrix``; random
        impacts over a matrix's locations take that matrix); :class:`InputError` if a
        location has no 3-D strike geometry (the 3-D impactor file's locations)."""
        layout = matrix if layout is None else layout
        data = load_impactor3d_data()
        require_3d_geometry(layout, data)
        locations = nearest_location(layout, data)
        first = first_tests(matrix)
        return cls(
            helmet=helmet,
            models=impactors3d_for_matrix(matrix, helmet, data=data, layout=layout),
            element_locations=tuple(int(i) for i in locations),
            element_rows=jnp.asarray(np.maximum(first, 0)[locations]),
            element_share=jnp.asarray(element_share(layout, data)),
            every_location=bool(np.all(first >= 0)),
        )

    def on(self, matrix: TestMatrix, layout: TestMatrix) -> "Matrix3DModel":
        """The model of another matrix's tests on the same locations (``layout``: the
        matrix this one was built for), in the same shell."""
        return Matrix3DModel.build(matrix, self.helmet, layout)

    def with_pads(self, pads: AbstractPad) -> Impactor3D:
        """``models`` with the per-test ``pads`` on the liner elements (every test's liner alike)."""
        if not self.every_location:
            raise InputError("per-test pads need a test at every location: give one pad per location")
        return self._with_elements(pads_on_elements(pads, self.element_rows, self.element_share))

    def _with_elements(self, elements: AbstractPad) -> Impactor3D:
        num_tests = jax.tree.leaves(self.models)[0].shape[0]  # every leaf leads with the test
        batched = jax.tree.map(
            lambda leaf: jnp.broadcast_to(leaf, (num_tests, *leaf.shape)) if eqx.is_array(leaf) else leaf, elements
        )
        return eqx.tree_at(lambda m: m.liner.pads, self.models, batched)

    def evaluate(self, matrix, pads, solver):
        return score_impacts3d(self.with_pads(pads), matrix.speed_m_s, solver)[0]

    def evaluate_locations(
        self, matrix: TestMatrix, location_pads: AbstractPad, solver: AbstractImpactSolver
    ) -> MatrixMetrics:
        """Every test of ``matrix`` with one pad per location (leading axis: the locations)."""
        elements = pads_on_elements(location_pads, np.asarray(self.element_locations), self.element_share)
        return score_impacts3d(self._with_elements(elements), matrix.speed_m_s, solver)[0]

    def reporting_solver(self, solver):
        return solver


MATRIX_MODELS = {model.name: model for model in (PlanarMatrixModel, Matrix3DModel)}
"""The models by name (:data:`IMPACT_MODELS`' order)."""
assert tuple(MATRIX_MODELS) == IMPACT_MODELS


def matrix_model(model: str, matrix: TestMatrix, helmet: str = DESIGN_SHELL) -> AbstractMatrixModel:
    """Impactor model ``model`` (:data:`IMPACT_MODELS`) prepared for ``matrix``;
    ``helmet`` names the 3-D model's shell. Build outside a trace."""
    if model == "planar":
        return PlanarMatrixModel()
    if model == "3d":
        return Matrix3DModel.build(matrix, helmet)
    raise ValueError(f"impactor model {model!r}: choose one of {', '.join(IMPACT_MODELS)}")


def evaluate_tests(model: str, matrix: TestMatrix, pads: AbstractPad, helmet: str, solver=None) -> MatrixMetrics:
    """Every test of ``matrix`` with ``pads`` by impactor model ``model``
    (:data:`IMPACT_MODELS`); ``helmet`` names the shell (the 3-D model's shell body: its
    mass from the paper's table). ``solver``: the model's own default if None."""
    prepared = matrix_model(model, matrix, helmet)
    return prepared.evaluate(matrix, pads, prepared.training_solver if solver is None else solver)
