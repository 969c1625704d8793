"""Impact scenarios: a head, a pad and a test condition."""

from ..solvers import Tsit5Solver
from .drop import DropImpact, DropSummary, DropTrajectory, summarise
from .drop_fast import DROP_BATCH_SOLVER, DROP_REPORTING_SOLVER, DropPeaks, drop_peaks_batch, drop_peaks_fixed_step
from .helmets import CONVENTIONAL_HELMETS, HELMETS, helmet_pads, single_pad
from .impactor import ImpactorRig, ImpactorState, LinearImpactor
from .impactor_solve import ImpactTrajectory, simulate_impact
from .matrix import MatrixMetrics, TestMatrix, evaluate_matrix, evaluate_test, load_test_matrix, pad_for_test
from .scoring import HelmetScore, score_helmet
from .settings import ScenarioSettings
