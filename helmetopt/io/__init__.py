"""Reading measured data."""

from .design import DesignFile, design_pads, read_design
from .drop_csv import DropRecord, read_drop_csv, reconstruct_drop
from .liner_design import LinerDesignFile, default_liner_design, read_liner_design
from .signals import MeasuredSignal, read_signal_csv
