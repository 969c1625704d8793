"""Time integrators for batched impact simulation."""

from .describe import solver_record
from .exponential_dirk import ExponentialDIRKSolver, LinearContactSystem
