"""The settings of the scenario a design study scores (its ``[scenario]`` section).

Plain frozen data: :mod:`helmetopt.io.config` parses a TOML file into it and checks its
values; the design problem (:mod:`helmetopt.optimize.problem`) builds its batch from it.
"""

import dataclasses

from ..constants import IMPACT_MODELS, PAPER_SPEEDS_M_S, TRAINING_SOLVERS_3D
from ..models.head import HYBRID_III_HEAD_MASS_KG, AbstractHead, build_head
from .drop import TRAINING_DROP_SETTINGS


@dataclasses.dataclass(frozen=True)
class ScenarioSettings:
    """Which impacts score the design. ``matrix``: the 24-test NFL linear-impactor
    matrix (8 locations x 3 speeds, THIM head), or the test-matrix file ``matrix``
    names (the layout of ``helmetopt/data/nfl_test_matrix.toml``; a relative path is
    taken from the config file's folder; ``optimize --matrix`` sets it). ``drop``:
    ``head`` (of ``rigid_mass_kg`` [kg] when rigid) at each speed [m/s] onto the pad
    backed by a rigid wall; ``num_samples``, ``rtol``, ``atol`` go to its solver;
    ``peak_sharpness`` is the smooth peak force's sharpness. A key of the other kind is
    refused (:data:`helmetopt.io.config.SCENARIO_KEYS`): the matrix's speeds are its
    file's. ``model`` (matrix only): the impactor model that simulates the matrix,
    ``planar`` (the fast screening model) or ``3d`` (docs/model.md section 16;
    :mod:`helmetopt.scenarios.impact_models`); ``optimize --model`` sets it.
    ``solver_3d`` (the 3-D model only): the solver the optimiser differentiates it with,
    ``rk4`` (fixed step, 6.25 us) or ``tsit5`` (adaptive, rtol 1e-8;
    :data:`~helmetopt.scenarios.impactor3d_score.TRAINING_SOLVERS_3D`)."""

    kind: str = "matrix"
    matrix: str = ""
    model: str = IMPACT_MODELS[0]
    solver_3d: str = TRAINING_SOLVERS_3D[0]
    head: str = "thim-ap"
    rigid_mass_kg: float = HYBRID_III_HEAD_MASS_KG
    speeds_m_s: tuple[float, ...] = PAPER_SPEEDS_M_S
    num_samples: int = TRAINING_DROP_SETTINGS.num_samples
    rtol: float = TRAINING_DROP_SETTINGS.rtol
    atol: float = TRAINING_DROP_SETTINGS.atol
    peak_sharpness: float = 200.0

    def head_model(self) -> AbstractHead:
        """The head model ``head`` names (of ``rigid_mass_kg`` for the rigid head)."""
        return build_head(self.head, self.rigid_mass_kg if self.head == "rigid" else None)
