"""The design optimiser: reparameterised damper designs, batches of impacts, weighted
objectives and the jitted Adam/L-BFGS loop (``helmetopt optimize``)."""

from .batches import AbstractImpactBatch, DropBatch, MatrixBatch
from .loop import OptimizationResult, OptimizerSettings, objective_gradient, optimize, step_trace_count
from .objectives import DesignObjective, evaluate_design
from .parameters import DamperDesign, trainable_filter
from .problem import DesignProblem, build_problem
