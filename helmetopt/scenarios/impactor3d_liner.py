"""The NFL tests on the 3-D model with a given liner (docs/model.md section 16.9): the
liner of a liner design (:class:`~helmetopt.optimize.liner_design.LinerDesign`), its
dampers at their own positions, in place of the data file's layout.

:class:`Liner3DModel` is the impactor model of an optimisation of a liner: every test
(and every random 3-D strike of :mod:`helmetopt.scenarios.sampling3d` the training set
adds) with the same liner, whose dampers' pads it takes as one traced argument, so that
a region's parameter moves each of its dampers in every test that loads them."""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import InputError
from ..models.liner import LinerElements
from ..models.pads.base import AbstractPad
from ..solvers import AbstractImpactSolver
from .impact_models import DESIGN_SHELL, AbstractMatrixModel, Matrix3DModel
from .impactor3d import Impactor3D
from .impactor3d_build import (
    element_share,
    impactor3d_for_strike,
    impactor3d_for_test,
    load_impactor3d_data,
    location_directions,
)
from .impactor3d_score import score_impacts3d
from .matrix import MatrixMetrics, TestMatrix
from .sampling import take_tests
from .sampling3d import RandomImpacts3D
from .sweep3d import helmet_impactor3d


def liner_shear(data: dict | None = None) -> tuple[float, float]:
    """The liner's shear law ``(k_t [N/m], c_t [N s/m])`` per element, from the 3-D
    impactor's data (ASSUMED there, with priors)."""
    liner = (load_impactor3d_data() if data is None else data)["liner"]
    return float(liner["shear_stiffness_N_m"]), float(liner["shear_damping_N_s_m"])


def _stacked(models: list[Impactor3D]) -> Impactor3D:
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)


def impactors3d_for_liner(
    matrix: TestMatrix,
    liner: LinerElements,
    helmet: str = "liquid",
    data: dict | None = None,
    layout: TestMatrix | None = None,
) -> Impactor3D:
    """Every test of ``matrix`` as one batched :class:`Impactor3D` (array leaves lead
    with the test) with ``liner`` between head and shell, whatever its number of
    elements, and ``helmet``'s shell body (mass from the paper's table); the rest of
    each test as :func:`~helmetopt.scenarios.impactor3d_build.impactor3d_for_test`
    builds it (``layout``: the matrix whose tests give each location's ram direction,
    default ``matrix``). The geometry is NumPy: build outside a trace (``liner`` may be
    traced)."""
    data = load_impactor3d_data() if data is None else data
    models = [
        eqx.tree_at(lambda m: m.liner, impactor3d_for_test(matrix, i, helmet, data, liner.pads, layout), liner)
        for i in range(matrix.num_tests)
    ]
    return _stacked(models)


def liner_impactor3d(matrix: TestMatrix, liner: LinerElements, helmet: str = "liquid", data: dict | None = None):
    """The 3-D impactor of ``matrix``'s rig with ``liner`` in ``helmet``'s shell, its
    strike geometry a placeholder that :func:`~helmetopt.scenarios.sweep3d.struck`
    replaces: the model of a 3-D sweep of a liner
    (:func:`~helmetopt.scenarios.sweep3d.sweep_metrics3d_for`)."""
    return eqx.tree_at(lambda m: m.liner, helmet_impactor3d(matrix, helmet, None, data), liner)


def nearest_locations3d(matrix: TestMatrix, impacts: RandomImpacts3D, data: dict) -> np.ndarray:
    """Per random 3-D strike, the shell location of ``matrix`` whose ram travel lies
    nearest its own (the helmet taken as symmetric about its mid-sagittal plane): the
    location a report names it after."""
    travel = np.asarray(impacts.direction)
    mirrored = travel * np.array([1.0, 0.0, 1.0]) + np.abs(travel) * np.array([0.0, 1.0, 0.0])
    directions = location_directions(matrix, data)
    directions = directions * np.array([1.0, 0.0, 1.0]) + np.abs(directions) * np.array([0.0, 1.0, 0.0])
    shell = np.asarray([region == "shell" for region in matrix.location_regions])
    return np.argmax(np.where(shell, mirrored @ directions.T, -np.inf), axis=1)


class Liner3DModel(AbstractMatrixModel):
    """The 3-D model of every row of a matrix with one liner: ``models`` (one
    :class:`Impactor3D` per row, array leaves leading with the row), each with the
    liner's elements; rows ``first_strike ..`` are random 3-D strikes (their geometry
    from :func:`~helmetopt.scenarios.sampling3d.sample_impacts3d`, named after the
    nearest location in ``matrix``), the rows before them the matrix's tests.
    :meth:`evaluate_dampers` puts one pad per damper on every row's liner (the design's
    dampers, stacked along the damper axis). ``share``: ``A_e / A_engaged``, what one
    damper carries of the head (the liner's drop certification,
    :meth:`~helmetopt.optimize.liner_design.LinerDesign.drop_dampers`). Trains and
    reports with the 3-D model's solver (:class:`Matrix3DModel`'s)."""

    name: ClassVar[str] = Matrix3DModel.name
    training_solver: ClassVar[AbstractImpactSolver] = Matrix3DModel.training_solver
    helmet: str = eqx.field(static=True)
    liner: LinerElements
    models: Impactor3D
    share: Float[Array, ""]
    first_strike: int = eqx.field(static=True)

    @classmethod
    def build(
        cls,
        matrix: TestMatrix,
        liner: LinerElements,
        helmet: str = DESIGN_SHELL,
        layout: TestMatrix | None = None,
        strikes: RandomImpacts3D | None = None,
    ) -> "Liner3DModel":
        """The model of ``matrix``'s tests with ``liner`` in ``helmet``'s shell (ram
        directions from ``layout``'s tests, default ``matrix``); with ``strikes``, the
        last ``len(strikes)`` rows of ``matrix`` are those random 3-D strikes
        (:func:`with_strikes3d` makes such a matrix). :class:`InputError` if a location
        has no 3-D strike geometry."""
        data = load_impactor3d_data()
        known = [row["name"] for row in data["location"]]
        layout = matrix if layout is None else layout
        unknown = [name for name in layout.location_names if name not in known]
        if unknown:
            raise InputError(
                f"location {unknown[0]!r} has no 3-D strike geometry (known: {', '.join(known)}); "
                "a liner is optimised on the 3-D model: use those names"
            )
        count = 0 if strikes is None else int(strikes.speed_m_s.shape[0])
        first = matrix.num_tests - count
        models = impactors3d_for_liner(take_tests(matrix, np.arange(first)), liner, helmet, data, layout)
        strikes_models = []
        for k in range(count):
            strike = impactor3d_for_strike(
                matrix,
                helmet,
                np.asarray(strikes.direction[k]),
                np.asarray(strikes.strike_point_m[k]),
                0.0,
                data,
                liner.pads,
            )
            strikes_models.append(eqx.tree_at(lambda m: m.liner, strike, liner))
        if strikes_models:
            models = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), models, _stacked(strikes_models))
        return cls(helmet, liner, models, jnp.asarray(element_share(layout, data)), first)

    def on(self, matrix: TestMatrix, layout: TestMatrix) -> "Liner3DModel":
        """The model of another matrix's tests (strikes at its locations) with the same
        liner, in the same shell; ``layout``: the matrix this one was built for."""
        return Liner3DModel.build(matrix, self.liner, self.helmet, layout)

    def evaluate(self, matrix, pads, solver):
        raise InputError(
            "a liner's 3-D model takes one pad per damper (evaluate_dampers), not one per test: "
            "score a liner design through MatrixBatch.evaluate_design"
        )

    def evaluate_dampers(
        self, matrix: TestMatrix, damper_pads: AbstractPad, solver: AbstractImpactSolver
    ) -> MatrixMetrics:
        """Every row with ``damper_pads`` (leading axis: the liner's dampers, in its order;
        they may be traced) on the liner."""
        num_rows = jax.tree.leaves(self.models)[0].shape[0]
        batched = jax.tree.map(
            lambda leaf: jnp.broadcast_to(leaf, (num_rows, *leaf.shape)) if eqx.is_array(leaf) else leaf, damper_pads
        )
        return score_impacts3d(eqx.tree_at(lambda m: m.liner.pads, self.models, batched), matrix.speed_m_s, solver)[0]

    def reporting_solver(self, solver):
        return solver


def with_strikes3d(matrix: TestMatrix, strikes: RandomImpacts3D, data: dict | None = None) -> TestMatrix:
    """``matrix``'s tests followed by one row per random 3-D strike: the first test of
    the strike's nearest location (:func:`nearest_locations3d`; its rig, facemask share
    and stroke are not read for a strike, :meth:`Liner3DModel.build` gives it its own
    geometry) at the strike's speed. The rows that label and bookkeep a training set."""
    data = load_impactor3d_data() if data is None else data
    nearest = nearest_locations3d(matrix, strikes, data)
    index = np.asarray(matrix.location_index)
    rows = np.asarray([int(np.flatnonzero(index == location)[0]) for location in nearest], dtype=int)
    joined = take_tests(matrix, np.concatenate([np.arange(matrix.num_tests), rows]))
    speeds = jnp.concatenate([matrix.speed_m_s, jnp.asarray(strikes.speed_m_s, dtype=float)])
    return eqx.tree_at(lambda m: m.speed_m_s, joined, speeds)
