"""Reading measured data."""

from .signals import MeasuredSignal, read_signal_csv
from .design import design_pads, read_design
