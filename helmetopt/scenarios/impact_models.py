"""The impactor models behind one contract (docs/model.md section 16.7).

Two models simulate the NFL linear-impactor matrix:

- ``"planar"``: the reduced-order planar model (docs/model.md sections 2-5), a fast
  screening model (fixed-step solver, the optimiser's default);
- ``"3d"``: the 3-D model of rigid bodies and a liner of pad elements
  (:mod:`helmetopt.scenarios.impactor3d`, adaptive Tsit5).

The contract: a model maps a test matrix and its per-test pads (leading axis
``n_tests``, as :func:`~helmetopt.scenarios.helmets.helmet_pads` or a design file
gives them) to a :class:`~helmetopt.scenarios.matrix.MatrixMetrics` of the same tests,
the same metrics in the same units (the ``smooth_*`` stand-ins included), which
:func:`~helmetopt.scenarios.scoring.score_helmet` scores alike. The planar reduction
test (tests/test_impactor3d.py) ties them: the 3-D model, set up as the planar one,
gives its peaks within 1 %.
"""

from ..constants import IMPACT_MODELS
from ..models.pads.base import AbstractPad
from .impactor3d_build import impactors3d_for_matrix
from .impactor3d_score import SOLVER_3D, score_impacts3d
from .matrix import BATCH_SOLVER, MatrixMetrics, TestMatrix, evaluate_matrix


def evaluate_tests(model: str, matrix: TestMatrix, pads: AbstractPad, helmet: str, solver=None) -> MatrixMetrics:
    """Every test of ``matrix`` with ``pads`` by impactor model ``model``
    (:data:`IMPACT_MODELS`); ``helmet`` names the shell (the 3-D model's shell body: its
    mass from the paper's table). ``solver``: the model's own default if None."""
    if model == "planar":
        return evaluate_matrix(matrix, pads, BATCH_SOLVER if solver is None else solver)
    if model == "3d":
        models = impactors3d_for_matrix(matrix, helmet, pads)
        return score_impacts3d(models, matrix.speed_m_s, SOLVER_3D if solver is None else solver)[0]
    raise ValueError(f"impactor model {model!r}: choose one of {', '.join(IMPACT_MODELS)}")
