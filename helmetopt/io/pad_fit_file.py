"""Read a fitted pad (``fit.json`` of ``helmetopt fit-pad``) back into the pad model it
fitted, so that a fit can stand wherever a helmet name can (``drop --pad``, ``compare``,
``evaluate --helmet``).

A fit record holds ``pad`` (the technology: foam, cone, beam, air), ``fitted`` (parameter
name -> ``{"value": ...}``, in the parameter's own SI unit), and the tested piece's
``area_m2`` and ``max_stroke_m``. The fitted pad is the built-in pad of that technology
(:func:`helmetopt.scenarios.helmets.single_pad`) with the fitted values in place of the
calibrated ones; its parameters that were not fitted keep the built-in values.
"""

import dataclasses
import math
from pathlib import Path

from .._plausibility import implausible
from .._schema import load_json
from .._validate import InputError
from ..models.pads.base import AbstractPad, replace_parameters
from ..scenarios.helmets import CONVENTIONAL_HELMETS, single_pad

MAX_FIT_BYTES = 2**20
"""Largest fit record read [bytes] (fit-pad writes about 2 kB): a regular file, its
nesting and digit runs bounded before parsing (:func:`helmetopt._schema.load_json`)."""
FIT_FORMAT = "helmetopt-pad-fit/1"
"""The ``format`` key ``fit-pad`` writes (a fit record without one is read too)."""


@dataclasses.dataclass(frozen=True)
class FittedPad:
    """A fit-pad result: ``technology``, fitted ``values`` by parameter name, and the
    tested piece's loaded area [m^2] and stroke [m]; ``source`` names the file."""

    technology: str
    values: dict[str, float]
    area_m2: float
    max_stroke_m: float
    source: str = ""

    def pad(self, area_m2: float | None = None, stroke_m: float | None = None) -> AbstractPad:
        """The fitted pad, over ``area_m2`` [m^2] with stroke ``stroke_m`` [m] (default:
        the tested piece's)."""
        area = self.area_m2 if area_m2 is None else area_m2
        stroke = self.max_stroke_m if stroke_m is None else stroke_m
        return replace_parameters(single_pad(self.technology, area, stroke), self.values)

    def label(self) -> str:
        """``foam fitted in fit.json``."""
        return f"{self.technology} fitted in {self.source}"


def is_pad_fit_file(path: str | Path) -> bool:
    """Whether ``path`` is a readable JSON file holding a fit record (keys ``pad`` and
    ``fitted``), as opposed to a design file or anything else."""
    try:
        record = load_json(path, "pad-fit file", MAX_FIT_BYTES)
    except InputError:
        return False
    return isinstance(record, dict) and "fitted" in record and "pad" in record


def read_pad_fit(path: str | Path) -> FittedPad:
    """The fitted pad in a ``fit.json``; a one-line :class:`InputError` naming the file
    and the entry when it is missing, not JSON, or not a fit of a known pad."""
    where = f"pad-fit file {str(path)!r}"
    record = load_json(path, "pad-fit file", MAX_FIT_BYTES)
    if not isinstance(record, dict) or not isinstance(record.get("fitted"), dict):
        raise InputError(f"{where} must hold a fit-pad JSON object with 'pad' and 'fitted' (fit-pad --out writes one)")
    if record.get("format", FIT_FORMAT) != FIT_FORMAT:
        raise InputError(f"{where} has format {record['format']!r}; this helmetopt reads {FIT_FORMAT!r}")
    technology = record.get("pad")
    if technology not in CONVENTIONAL_HELMETS:
        raise InputError(f"{where}: pad {technology!r} is not one of {', '.join(CONVENTIONAL_HELMETS)}")
    area = _number(where, "area_m2", record.get("area_m2"), "pad_area_m2")
    stroke = _number(where, "max_stroke_m", record.get("max_stroke_m"), "stroke_m")
    base = single_pad(technology, area, stroke)
    values = {}
    for name, entry in record["fitted"].items():
        value = entry.get("value") if isinstance(entry, dict) else None
        if not hasattr(base, name):
            raise InputError(f"{where}: fitted {name!r} is not a parameter of the {technology} pad")
        values[name] = _number(where, f"fitted {name} value", value)
    return FittedPad(technology, values, area, stroke, str(path))


def _number(where: str, entry: str, value, quantity: str | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{where}: {entry} must be a finite number > 0, got {value!r}")
    if quantity is not None and (message := implausible(quantity, value)) is not None:
        raise InputError(f"{where}: {entry} {message}")
    return float(value)
