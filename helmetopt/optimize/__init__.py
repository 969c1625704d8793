"""Optimisation: the force optimal-control problem on THIM and its solvers.

``casadi_ref.solve_casadi`` (the IPOPT reference) needs the ``[casadi]`` extra and is
imported from :mod:`helmetopt.optimize.casadi_ref` directly.
"""

from .auglag import AugmentedLagrangian, ConstrainedResult
from .ocp import FORMULATIONS, OBJECTIVES, ForceOCP, ImpactCase, OCPSolution, paper_cases
from .zoh import EnergyPartition, constant_force_N, constant_force_partition, energy_partition, simulate_zoh, zoh_matrices
