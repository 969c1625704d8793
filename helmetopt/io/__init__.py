"""Reading measured data."""

from .signals import MeasuredSignal, read_signal_csv
