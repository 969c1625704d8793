"""Pads: the abstract interface, the bottoming contact, and concrete absorbers."""

from .air import AirDamper
from .base import AbstractPad, BottomingContact
from .buckling import AbstractBucklingPad, BucklingBeam, BucklingCone
from .choice import PadChoice
from .fluid import FluidDamper, hydraulic_constant_from_geometry
from .foam import FoamPad
from .orifice import AbstractOrifice, ConstantForceOrifice, KnotOrifice, default_knot_fractions
