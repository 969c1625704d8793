"""The layout of a test-matrix TOML file (``helmetopt/data/nfl_test_matrix.toml`` is one),
checked before it is read: a user's own speeds, locations or geometry fail on the first
bad entry with one line naming it, its file and the fix, instead of deep in a simulation.

:data:`MATRIX_SCHEMA` gives every key, its unit and its range with the reason; every
key is required except a location's ``description``; location names are identifiers
(:data:`helmetopt._schema.IDENTIFIER`) and distinct, and a rotation axis is not zero.
"""

import dataclasses
import math

from .._errors import InputError
from .._schema import Bound, Field, Table, check_table
from ..models.lossy_spring import LossySpring

REGIONS = ("shell", "facemask")
MAX_SPEEDS = 32
MAX_LOCATIONS = 64
"""Most speeds and locations of a matrix (numeric: the NFL matrix has 3 x 8; the batch
of tests is their product, each a simulation)."""

_SHARE = Bound(0.0, 1.0, "[-]", "physical", "a share of a load or of an area")
_STIFFNESS = Bound(
    1e3,
    1e8,
    "N/m",
    "physical",
    "helmet shells, ram caps and facemasks are 1e4-1e6 N/m; 1e8 N/m is a steel bar, and stiffer springs only "
    "shorten the solver's steps",
)
_SPRING = tuple(
    Field(
        f.name,
        "float",
        bound=_SHARE if f.name == "return_fraction" else _STIFFNESS,
        required=True,
    )
    for f in dataclasses.fields(LossySpring)
)
MATRIX_SCHEMA = Table(
    "test matrix",
    (
        Field(
            "speeds_m_s",
            "float",
            "ram speeds",
            Bound.plausible("speed_m_s"),
            required=True,
            many=(1, MAX_SPEEDS),
            slips="speed_m_s",
        ),
    ),
    (
        Table(
            "rig",
            (
                Field(
                    "ram_mass_kg",
                    "float",
                    bound=Bound(
                        1.0, 100.0, "kg", "physical", "linear-impactor rams are 13-16 kg, pendulums up to 40 kg"
                    ),
                    required=True,
                ),
                Field(
                    "shell_mass_kg",
                    "float",
                    bound=Bound(0.01, 5.0, "kg", "physical", "a whole football helmet is 1.5-2.5 kg"),
                    required=True,
                ),
                Field(
                    "carriage_mass_kg",
                    "float",
                    bound=Bound(1.0, 200.0, "kg", "physical", "sliding carriages with headform and neck are 10-30 kg"),
                    required=True,
                ),
            ),
            required=True,
        ),
        Table("shell", _SPRING, required=True),
        Table("facemask", _SPRING, required=True),
        Table(
            "pads",
            (Field("engaged_area_m2", "float", bound=Bound.plausible("pad_area_m2"), required=True),),
            required=True,
        ),
        Table(
            "geometry",
            (
                Field(
                    "eccentricity_scale",
                    "float",
                    bound=Bound(
                        0.0, 5.0, "[-]", "physical", "a factor on assumed moment arms (calibrated 1.09)", low_open=True
                    ),
                    required=True,
                ),
            ),
            required=True,
        ),
        Table(
            "location",
            (
                Field("name", "identifier", "a distinct name", required=True),
                Field("region", "str", choices=REGIONS, required=True),
                Field(
                    "azimuth_deg",
                    "float",
                    "ram direction in the head's horizontal plane",
                    Bound(-360.0, 360.0, "deg", "physical", "one turn either way"),
                    required=True,
                ),
                Field(
                    "base_eccentricity_m",
                    "float",
                    "moment arm of the impact line below the head CG",
                    Bound(
                        -0.15,
                        0.15,
                        "m",
                        "physical",
                        "a head is about 0.2 m across; a line further from its CG misses it",
                    ),
                    required=True,
                ),
                Field("max_stroke_m", "float", bound=Bound.plausible("stroke_m"), required=True, slips="stroke_m"),
                Field("facemask_fraction", "float", bound=_SHARE, required=True),
                Field(
                    "rotation_axis",
                    "float",
                    "axis of the induced rotation, head frame",
                    Bound(-1e3, 1e3, "[-]", "numeric", "a direction; it is normalised"),
                    required=True,
                    many=(3, 3),
                ),
                Field("description", "str"),
            ),
            required=True,
            many=(1, MAX_LOCATIONS),
        ),
    ),
)
"""Every key of a test-matrix file, with its unit and range."""


def check_matrix_tables(data: dict, where: str) -> None:
    """Raise :class:`InputError` at the first entry of the parsed tables ``data`` that
    breaks :data:`MATRIX_SCHEMA`, a zero rotation axis or a repeated location name;
    ``where`` names the file in the message."""
    layout = "; follow the layout of helmetopt/data/nfl_test_matrix.toml"
    try:
        check_table(data, MATRIX_SCHEMA, where)
    except InputError as error:
        raise InputError(f"{error}{layout}") from None
    names = []
    for i, location in enumerate(data["location"], start=1):
        if math.hypot(*location["rotation_axis"]) == 0:
            raise InputError(f"{where}: [[location]] {i} ({location['name']}) rotation_axis must not be zero{layout}")
        names.append(location["name"])
    if len(set(names)) < len(names):
        raise InputError(f"{where}: [[location]] name must differ between locations, got {names}{layout}")
