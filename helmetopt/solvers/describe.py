"""What produced a number, and back: a solver from its ``"solver"`` record
(:meth:`~helmetopt.solvers.AbstractImpactSolver.record`)."""

import dataclasses

from .._validate import InputError, require_choice
from .adaptive import Tsit5Solver
from .base import AbstractImpactSolver
from .exponential_dirk import ExponentialDIRKSolver
from .runge_kutta4 import FixedStepRK4Solver

SOLVERS = {cls.__name__: cls for cls in (ExponentialDIRKSolver, FixedStepRK4Solver, Tsit5Solver)}
"""The final solver classes, by the ``name`` their records carry."""


def solver_from_record(record: dict) -> AbstractImpactSolver:
    """The solver whose :meth:`~helmetopt.solvers.AbstractImpactSolver.record` is
    ``record`` (a JSON output's ``"solver"``): its class by ``name``, every setting by
    its field's name. Raises :class:`~helmetopt.InputError` for an unknown name or a
    missing setting."""
    require_choice("solver", record.get("name"), SOLVERS)
    cls = SOLVERS[record["name"]]
    names = [field.name for field in dataclasses.fields(cls)]
    missing = [name for name in names if name not in record]
    if missing:
        raise InputError(f"solver record of {record['name']} lacks {', '.join(missing)}; write it with record()")
    return cls(**{name: record[name] for name in names})
