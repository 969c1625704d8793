"""Time integrators for batched impact simulation."""

from .adaptive import Tsit5Solver
from .base import AbstractAdaptiveImpactSolver, AbstractImpactSolver, ImpactPeaks, ImpactSegment, ImpactSolution
from .describe import SOLVERS, solver_from_record
from .exponential_dirk import ExponentialDIRKSolver, LinearContactSystem
from .runge_kutta4 import FixedStepRK4Solver
