"""Head and pad models."""

from .head import HYBRID_III_HEAD_MASS_KG, THIM, AbstractHead, RigidHead
from .pads import (
    AbstractOrifice,
    AbstractPad,
    BottomingContact,
    ConstantForceOrifice,
    FluidDamper,
    KnotOrifice,
)
