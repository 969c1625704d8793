"""Monte Carlo sweep of the 3-D impactor: one helmet or design over random 3-D impacts.

The chunking, padding, result checks, streaming statistics and their merge across
processes are the planar sweep's (:func:`~helmetopt.scenarios.sweep.sweep_chunks`);
what differs is the draw (:func:`~helmetopt.scenarios.sampling3d.sample_impacts3d`)
and the per-chunk simulation: one :class:`~helmetopt.scenarios.impactor3d.Impactor3D`
of the helmet (its shell, liner and rig), into which each impact puts its strike
geometry (travel, struck point, mounted orientation) and THIM's skull mass, vmapped over
the chunk and scored by :func:`~helmetopt.scenarios.impactor3d_score.score_impact3d`.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import numpy as np

from ..models.pads.base import AbstractPad
from ..solvers import AbstractImpactSolver
from . import impactor3d_score
from .impactor3d import Impactor3D
from .impactor3d_build import impactor3d_for_strike, liner_pads_from_tests, load_impactor3d_data
from .matrix import TestMatrix
from .sampling3d import Impact3DDistribution, RandomImpacts3D, sample_impacts3d
from .sweep import SWEEP_FIELDS, StreamingStatistics, sweep_chunks


def helmet_impactor3d(
    matrix: TestMatrix, helmet: str, pads: AbstractPad | None = None, data: dict | None = None
) -> Impactor3D:
    """The 3-D impactor of ``helmet`` (its shell body), with ``pads`` (per test of
    ``matrix``, as the planar matrix takes them: a design file's dampers) on the liner
    elements of their regions, default ``helmet``'s own; its strike geometry is a
    placeholder that :func:`struck` replaces."""
    data = load_impactor3d_data() if data is None else data
    liner_pads = None if pads is None else liner_pads_from_tests(pads, matrix, data)
    return impactor3d_for_strike(
        matrix, helmet, np.array([-1.0, 0.0, 0.0]), np.array([0.14, 0.0, 0.0]), 0.0, data, liner_pads
    )


def struck(model: Impactor3D, impacts: RandomImpacts3D) -> Impactor3D:
    """``model`` with the strike of ``impacts`` (one impact, or a batch: then the
    returned model's geometry and skull mass lead with the impact) and no facemask share."""
    return eqx.tree_at(
        lambda m: (
            m.geometry.direction,
            m.geometry.strike_point_m,
            m.geometry.mount_orientation,
            m.head.skull_mass_kg,
            m.facemask_fraction,
        ),
        model,
        (
            impacts.direction,
            impacts.strike_point_m,
            impacts.mount_orientation,
            impacts.skull_mass_kg,
            0.0 * impacts.skull_mass_kg,
        ),
    )


def chunk_models3d(model: Impactor3D, impacts: RandomImpacts3D) -> Impactor3D:
    """``model`` once per impact of the chunk ``impacts`` (array leaves leading with the
    impact), each with its impact's strike (:func:`struck`): the batch that
    :func:`~helmetopt.scenarios.impactor3d_score.scored_fields3d` scores. Built on the host."""
    count = int(np.shape(impacts.speed_m_s)[0])

    def batched(leaf):
        return np.broadcast_to(np.asarray(leaf), (count, *np.shape(leaf))) if eqx.is_array(leaf) else leaf

    return struck(jax.tree.map(batched, model), impacts)


def sweep_metrics3d_for(
    model: Impactor3D, solver: AbstractImpactSolver | None = None
) -> Callable[[RandomImpacts3D], dict]:
    """The sweep's per-impact metrics (:data:`SWEEP_FIELDS`) of a chunk of random 3-D
    impacts on ``model`` (:func:`helmet_impactor3d`), solved by ``solver`` (default
    :data:`~helmetopt.scenarios.impactor3d_score.SOLVER_3D` as it is when called): the
    chunk's models (:func:`chunk_models3d`) scored by ``evaluate --model 3d``'s program
    (:func:`~helmetopt.scenarios.impactor3d_score.scored_fields3d`), one compiled
    program for every chunk of a size."""
    solver = impactor3d_score.SOLVER_3D if solver is None else solver

    def metrics_for(impacts: RandomImpacts3D) -> dict:
        scored = impactor3d_score.scored_fields3d(chunk_models3d(model, impacts), impacts.speed_m_s, solver)
        return {name: scored[name] for name in SWEEP_FIELDS}

    return metrics_for


def run_sweep3d(
    metrics_for: Callable[[RandomImpacts3D], dict],
    num_samples: int,
    chunk_size: int = 64,
    seed: int = 0,
    distribution: Impact3DDistribution = Impact3DDistribution(),
    progress: bool = True,
    data: dict | None = None,
) -> StreamingStatistics:
    """Statistics of ``metrics_for`` (e.g. :func:`sweep_metrics3d_for`) over
    ``num_samples`` random 3-D impacts of ``seed`` (:func:`sample_impacts3d` on the
    shell of ``data``, default the built-in file), by the planar sweep's chunked path
    (:func:`~helmetopt.scenarios.sweep.sweep_chunks`)."""
    data = load_impactor3d_data() if data is None else data

    def draw(count: int, first: int) -> RandomImpacts3D:
        return sample_impacts3d(count, seed, distribution, first, data)

    return sweep_chunks(draw, metrics_for, num_samples, chunk_size, seed, progress)
