"""Optimisation: the damper design optimiser (``helmetopt optimize``) and the force
optimal-control problem on THIM.

Design: reparameterised damper designs, batches of impacts, named scenarios scored beside
them, weighted objectives and the jitted Adam/L-BFGS loop. Optimal control: exact ZOH
transcription, augmented-Lagrangian JAX solver; ``casadi_ref.solve_casadi`` (the IPOPT reference) needs the ``[casadi]``
extra and is imported from :mod:`helmetopt.optimize.casadi_ref` directly.
"""

from .auglag import AugmentedLagrangian, ConstrainedResult
from .batches import AbstractImpactBatch, DropBatch, MatrixBatch
from .liner_design import LinerDesign
from .loop import OptimizationResult, OptimizerSettings, objective_gradient, optimize, step_trace_count
from .objectives import DesignObjective, evaluate_design
from .ocp import ForceOCP, ImpactCase, OCPSolution, paper_cases
from .ocp_variants import FORMULATIONS, OBJECTIVES, Delta, Elastic, Paper, WellPosed
from .parameters import DamperDesign, trainable_filter
from .problem import DesignProblem, build_problem
from .scenario_set import AbstractScenario, CertificationScenario, ImpactScenario, ScenarioBatch, ScenarioSet
from .settings import (
    ConstraintSettings,
    DesignSettings,
    NamedScenarioSettings,
    ObjectiveSettings,
    OutputSettings,
    RobustSettings,
    StudySettings,
)
from .zoh import (
    EnergyPartition,
    constant_force_N,
    constant_force_partition,
    energy_partition,
    simulate_zoh,
    zoh_matrices,
)
