"""Pads: the abstract interface, the bottoming contact, and concrete absorbers."""

from .base import AbstractPad, BottomingContact
from .fluid import FluidDamper, hydraulic_constant_from_geometry
from .orifice import AbstractOrifice, ConstantForceOrifice, KnotOrifice, default_knot_fractions
from .air import AirDamper
from .buckling import AbstractBucklingPad, BucklingBeam, BucklingCone
from .foam import FoamPad
