"""Time integrators for batched impact simulation."""

from .exponential_dirk import LinearContactSystem, ExponentialDIRKSolver
from .describe import solver_record
