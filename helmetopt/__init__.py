"""helmetopt: a differentiable JAX optimizer for helmet energy absorbers.

Importing the package switches JAX to float64 (see ``helmetopt/_x64.py``).
"""

from . import _x64  # noqa: F401  (must run before any array is created)
from ._validate import InputError
from .models import (
    HYBRID_III_HEAD_MASS_KG,
    THIM,
    AbstractHead,
    AbstractOrifice,
    AbstractPad,
    BottomingContact,
    ConstantForceOrifice,
    FluidDamper,
    KnotOrifice,
    RigidHead,
)
from .scenarios import DropImpact, DropTrajectory

__version__ = "0.1.0"
