"""Time integrators for batched impact simulation."""

from .adaptive import Tsit5Solver
from .base import AbstractImpactSolver, ImpactSolution
from .describe import solver_record
from .exponential_dirk import ExponentialDIRKSolver, LinearContactSystem
