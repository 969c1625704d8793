"""Head and pad models."""

from .head import HEADS, HYBRID_III_HEAD_MASS_KG, THIM, AbstractHead, RigidHead, build_head
from .pads import (
    AbstractOrifice,
    AbstractPad,
    BottomingContact,
    ConstantForceOrifice,
    FluidDamper,
    KnotOrifice,
)
