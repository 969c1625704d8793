"""Time integrators for batched impact simulation."""

from .split_step import LinearContactSystem, SplitStepSolver
