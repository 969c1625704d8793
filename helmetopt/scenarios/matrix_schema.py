"""The layout of a test-matrix TOML file (``helmetopt/data/nfl_test_matrix.toml`` is one),
checked before it is read: a user's own speeds, locations or geometry fail on the first
bad entry with one line naming it, its file and the fix, instead of deep in a simulation.

Every key is required except a location's ``description``; numbers must be finite,
speeds, masses, stiffnesses, areas and strokes positive (and plausible for a helmet
test), shares in [0, 1], and location names distinct.
"""

import dataclasses
import math

from .._errors import InputError
from .._plausibility import implausible
from ..models.lossy_spring import LossySpring
from .impactor import ImpactorRig

_SPRING_KEYS = tuple(field.name for field in dataclasses.fields(LossySpring))
SECTIONS = {
    "rig": tuple(field.name for field in dataclasses.fields(ImpactorRig)),
    "shell": _SPRING_KEYS,
    "facemask": _SPRING_KEYS,
    "pads": ("engaged_area_m2",),
    "geometry": ("eccentricity_scale",),
}
"""Table -> its keys (all required)."""
LOCATION_KEYS = (
    "name",
    "region",
    "azimuth_deg",
    "base_eccentricity_m",
    "max_stroke_m",
    "facemask_fraction",
    "rotation_axis",
)
"""Keys every ``[[location]]`` needs; ``description`` may be added."""
REGIONS = ("shell", "facemask")
TOP_LEVEL = ("speeds_m_s", *SECTIONS, "location")
_SHARES = {"return_fraction", "facemask_fraction"}
_FREE_SIGN = {"azimuth_deg", "base_eccentricity_m"}


def check_matrix_tables(data: dict, where: str) -> None:
    """Raise :class:`InputError` at the first entry of the parsed tables ``data`` that
    breaks the layout; ``where`` names the file in the message."""

    def fail(entry: str, problem: str) -> None:
        raise InputError(f"{where}: {entry} {problem}; follow the layout of helmetopt/data/nfl_test_matrix.toml")

    _known("", data, TOP_LEVEL, (), fail)
    speeds = data["speeds_m_s"]
    if not isinstance(speeds, list) or not speeds:
        fail("speeds_m_s", f"must be a non-empty list of speeds [m/s], got {speeds!r}")
    for speed in speeds:
        _number("speeds_m_s", speed, fail, positive=True, quantity="speed_m_s")
    for section, keys in SECTIONS.items():
        table = data[section]
        if not isinstance(table, dict):
            fail(f"[{section}]", f"must be a table, got {table!r}")
        _known(f"[{section}] ", table, keys, (), fail)
        for key in keys:
            _number(f"[{section}] {key}", table[key], fail, positive=key not in _SHARES, share=key in _SHARES)
    locations = data["location"]
    if not isinstance(locations, list) or not locations:
        fail("[[location]]", "must be one or more location tables")
    names = []
    for i, location in enumerate(locations, start=1):
        label = f"[[location]] {i}"
        if not isinstance(location, dict):
            fail(label, f"must be a table, got {location!r}")
        if isinstance(location.get("name"), str):
            label += f" ({location['name']})"
        _known(f"{label} ", location, LOCATION_KEYS, ("description",), fail)
        _location(label, location, fail)
        names.append(location["name"])
    if len(set(names)) < len(names):
        fail("[[location]] name", f"must differ between locations, got {names}")


def _known(prefix: str, table: dict, required: tuple, optional: tuple, fail) -> None:
    unknown = [key for key in table if key not in (*required, *optional)]
    if unknown:
        fail(f"{prefix}key {unknown[0]!r}", f"is unknown (keys: {', '.join(required + optional)})")
    missing = [key for key in required if key not in table]
    if missing:
        name = missing[0]
        fail(f"[{name}]" if not prefix and name in SECTIONS else f"{prefix}key {name!r}", "is missing")


def _location(label: str, location: dict, fail) -> None:
    if not isinstance(location["name"], str) or not location["name"]:
        fail(f"{label} name", f"must be a non-empty string, got {location['name']!r}")
    if location["region"] not in REGIONS:
        fail(f"{label} region", f"must be one of {', '.join(REGIONS)}, got {location['region']!r}")
    for key in ("azimuth_deg", "base_eccentricity_m", "max_stroke_m", "facemask_fraction"):
        quantity = "stroke_m" if key == "max_stroke_m" else None
        _number(f"{label} {key}", location[key], fail, key not in _FREE_SIGN, key in _SHARES, quantity)
    axis = location["rotation_axis"]
    if not isinstance(axis, list) or len(axis) != 3:
        fail(f"{label} rotation_axis", f"must be 3 numbers (x, y, z in the head frame), got {axis!r}")
    for component in axis:
        _number(f"{label} rotation_axis", component, fail)
    if math.hypot(*axis) == 0:
        fail(f"{label} rotation_axis", "must not be zero")


def _number(entry: str, value, fail, positive=False, share=False, quantity=None) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        fail(entry, f"must be a finite number, got {value!r}")
    if share and not 0 <= value <= 1:
        fail(entry, f"is a share and must lie in [0, 1], got {value!r}")
    if positive and not share and value <= 0:
        fail(entry, f"must be > 0, got {value!r}")
    if quantity is not None and (message := implausible(quantity, value)) is not None:
        fail(entry, message)
