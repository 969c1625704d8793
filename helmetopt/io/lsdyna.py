"""LS-DYNA keyword export of a designed fluid damper (MAT_070, hydraulic only).

The file is a self-contained include: ``*KEYWORD``, then for each location a ``*PART``
whose ``*SECTION_BEAM`` is a discrete beam (ELFORM 6) of material
``*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM`` (card 1 ``MID RO CO N P0 PA AP KH``, card 2
``LCID FR SCLF CLEAR``), whose ``*DEFINE_CURVE`` is the orifice area a0 vs element
deflection S, and ``*END`` (docs/model.md section 3; LS-DYNA Theory Manual eq. 19.70.1,
``F = SCLF {KH (V/a0)^2 + [P0 (CO/(CO-S))^N - PA] AP}``; the gas terms are off,
``P0 = PA = 0``). A location's part, section, material and curve share one ID, the ID
offset + 1 + its position. Each keyword's values are kept to the digits it can hold:
the section and material are in LS-DYNA's long format (``*NAME+``, 20-character fields),
and so are the curve's points (its standard 20-character columns). A real in a
20-character field, after the blank that keeps fields apart, has 19 characters: it is
written exactly where its shortest round-trip text fits (``1.7634528193746E-6``), else
with the most significant digits that fit: 15 for a positive value with a one-digit
exponent (KH and areas in either unit system), 12 in the worst case (a negative value
with a three-digit exponent). The 17 digits that round-trip every double do not always
fit: ``-1.2345678901234567E-300`` is 24 characters. The 10-character fields hold only
integers and values they write exactly. :mod:`helmetopt.io.lsdyna_drop` builds a
complete drop deck of one damper from the same cards.
"""

import dataclasses

import numpy as np

from .._schema import require_identifier
from .._validate import InputError, require_choice
from ..models.pads.orifice import KnotOrifice, sampled_area_m2


@dataclasses.dataclass(frozen=True)
class UnitSystem:
    """A consistent LS-DYNA unit system, as factors from SI to it."""

    name: str
    header: str
    length: float
    time: float
    mass: float

    def area(self, value_m2):
        return np.asarray(value_m2) * self.length**2

    def hydraulic_constant(self, value_kg_m3):
        """KH is N s^2 m^2 = kg m^3 in SI (``F = KH (V/a0)^2``)."""
        return np.asarray(value_kg_m3) * self.mass * self.length**3

    def density(self, value_kg_m3):
        return np.asarray(value_kg_m3) * self.mass / self.length**3

    def distance(self, value_m):
        return np.asarray(value_m) * self.length

    def velocity(self, value_m_s):
        return np.asarray(value_m_s) * self.length / self.time

    def lumped_mass(self, value_kg):
        return np.asarray(value_kg) * self.mass

    def duration(self, value_s):
        return np.asarray(value_s) * self.time

    def force(self, value_N):
        return np.asarray(value_N) * self.mass * self.length / self.time**2


UNIT_SYSTEMS = {
    "SI": UnitSystem(
        "SI", "length m, time s, mass kg, force N, velocity m/s, KH kg m^3 (N s^2 m^2), area m^2", 1.0, 1.0, 1.0
    ),
    "mm-ms-kg": UnitSystem(
        "mm-ms-kg",
        "length mm, time ms, mass kg, force kN, velocity mm/ms (= m/s), KH kg mm^3, area mm^2",
        1e3,
        1e3,
        1.0,
    ),
}

OIL_DENSITY_KG_M3 = 870.0
"""RO of the beam [kg/m^3]; discrete beams need a density, it does not enter the force."""
CURVE_POINTS = 101
LONG_FIELD = 20
"""Width of a long-format field; a real takes at most ``LONG_FIELD - 1`` characters of
it, after a blank, so that fields never run together."""
LONG_MIN_DIGITS = 12
"""Significant digits a long-format real always keeps: the worst case, a negative value
with a three-digit exponent, ``-1.23456789012E-300``, is 19 characters (:func:`_real_text`)."""
MAX_ID = 99_999_999
"""The largest ID an 8-digit-wide LS-DYNA integer field is certain to take."""


def _short(value, width: int = 10) -> str:
    """One ``width``-character field that holds ``value`` exactly (integers, and reals
    such as 0.0 or 1.0); anything it would round is a bug in the caller."""
    if isinstance(value, (int, np.integer)):
        text = str(int(value))
    else:
        text = next((t for t in (repr(float(value)), f"{value:.6g}") if float(t) == value), repr(float(value)))
    if len(text) >= width or not (isinstance(value, (int, np.integer)) or float(text) == value):
        raise InputError(f"{value!r} does not fit a {width}-character LS-DYNA field exactly")
    return text.rjust(width)


def _real_text(value: float, width: int = LONG_FIELD - 1) -> str:
    """``value`` in at most ``width`` characters: exactly (the shortest text that reads
    back as the same double) where that fits, else the most significant digits that fit,
    positional or with an unpadded exponent (``1.7634528193746E-6``). A double needs up
    to 17 digits to round-trip and those do not always fit: a positive value with a
    one-digit exponent keeps 15, the worst case :data:`LONG_MIN_DIGITS`."""
    exact = [np.format_float_positional(value, unique=True), np.format_float_scientific(value, exp_digits=1)]
    fitting = [text for text in exact if len(text) <= width]
    if fitting:
        return min(fitting, key=len).upper()
    for digits in range(16, 0, -1):
        for text in (
            np.format_float_positional(value, precision=digits, unique=False, fractional=False, trim="."),
            np.format_float_scientific(value, precision=digits - 1, unique=False, exp_digits=1, trim="."),
        ):
            if len(text) <= width:
                return text.upper()
    raise ValueError(f"{value!r} does not fit a {width}-character field")


def _long(value) -> str:
    """One :data:`LONG_FIELD`-character field: integers as is, reals by
    :func:`_real_text`, always after a blank so that fields never run together."""
    if isinstance(value, (int, np.integer)):
        return _short(value, LONG_FIELD)
    value = float(value)
    if not np.isfinite(value):
        raise InputError(f"{value!r} is not a number LS-DYNA can read")
    return _real_text(value).rjust(LONG_FIELD)


def card(values, long: bool = False) -> str:
    return "".join((_long if long else _short)(v) for v in values)


def schedule_curve(location: dict, points: int = CURVE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Deflection [m] and orifice area [m^2] of a design.json location, sampled densely
    over its stroke from the same monotone cubic the simulation uses, then held at the
    floor area to twice the stroke so that LS-DYNA never extrapolates the curve."""
    stroke = float(location["max_stroke_m"])
    knots = np.asarray(location["knot_stroke_m"], dtype=float)
    orifice = KnotOrifice.from_areas(knots / stroke, location["area_m2"])
    deflection = np.linspace(0.0, stroke, points)
    area = np.asarray(sampled_area_m2(orifice, deflection, stroke))
    return np.append(deflection, 2 * stroke), np.append(area, area[-1])


def check_id_offset(id_offset, count: int) -> None:
    """``id_offset`` leaves room for ``count`` IDs above it in the 8-digit ID fields."""
    top = MAX_ID - count
    if isinstance(id_offset, bool) or not isinstance(id_offset, (int, np.integer)) or not 0 <= id_offset <= top:
        raise InputError(
            f"ID offset must be a whole number in 0..{top} ({count} ID(s) above it must fit LS-DYNA's "
            f"8-digit ID fields, <= {MAX_ID}), got {id_offset!r}"
        )


def keyword_text(locations: list[dict], units: str = "SI", id_offset: int = 0) -> str:
    """The ``.k`` include for these design.json locations in the chosen unit system, with
    IDs ``id_offset + 1``, ``id_offset + 2``, ... (one per location, for its part,
    section, material and curve)."""
    require_choice("unit system", units, UNIT_SYSTEMS)
    check_id_offset(id_offset, len(locations))
    u = UNIT_SYSTEMS[units]
    first = id_offset + 1
    lines = [
        "*KEYWORD",
        "$ helmetopt fluid-damper design: MAT_070 hydraulic only (P0 = PA = 0), one part per location",
        f"$ units ({u.name}): {u.header}",
        f"$ IDs {first}..{first + len(locations) - 1}: each location's PID = SECID = MID = LCID",
    ]
    for number, location in enumerate(locations, start=first):
        lines += damper_lines(u, location, number)
    lines.append("*END")
    return "\n".join(lines) + "\n"


def beam_mass_kg(location: dict) -> float:
    """Mass of the damper's discrete beam [kg]: RO x VOL, the oil column (see the
    section card of :func:`damper_lines`)."""
    return OIL_DENSITY_KG_M3 * float(location["piston_area_m2"]) * float(location["max_stroke_m"])


def damper_lines(u: UnitSystem, location: dict, number: int) -> list[str]:
    """The ``*PART``, ``*SECTION_BEAM``, ``*MAT_070`` and ``*DEFINE_CURVE`` of one
    design.json location, all with ID ``number``. The location's name goes into a
    comment and the part's title: one that is not an identifier (a newline and a
    keyword card in it) is refused, and so is a value no field can hold (not finite)."""
    name = require_identifier("LS-DYNA deck: location name", location["name"])
    try:
        return _damper_lines(u, location, number)
    except InputError as error:
        raise InputError(f"LS-DYNA deck, location {name}: {error}") from None


def _damper_lines(u: UnitSystem, location: dict, number: int) -> list[str]:
    stroke = float(u.distance(location["max_stroke_m"]))
    return [
        f"$ location {location['name']}: stroke {stroke!r}, region {location.get('region', 0)}",
        *part_lines(f"helmetopt damper {location['name']}", number, number),
        *material_lines(u, location, number),
    ]


def part_lines(title: str, pid: int, secid_mid: int) -> list[str]:
    """A ``*PART`` of ID ``pid`` whose section and material are ``secid_mid``."""
    return [
        "*PART",
        title[:70],
        "$#     PID     SECID       MID     EOSID      HGID      GRAV    ADPOPT      TMID",
        card([pid, secid_mid, secid_mid, 0, 0, 0, 0, 0]),
    ]


def material_lines(u: UnitSystem, location: dict, number: int) -> list[str]:
    """The ``*SECTION_BEAM``, ``*MAT_070`` and ``*DEFINE_CURVE`` of one design.json
    location (or liner region), all with ID ``number``."""
    deflection_m, area_m2 = schedule_curve(location)
    stroke = float(u.distance(location["max_stroke_m"]))
    piston = float(u.area(location["piston_area_m2"]))
    density = float(u.density(OIL_DENSITY_KG_M3))
    lines = [
        "*SECTION_BEAM+",
        "$#             SECID              ELFORM                SHRF             QR/IRID"
        "                 CST               SCOOR",
        # ELFORM 6: discrete beam; SCOOR 2: its r axis runs from node 1 to node 2,
        # the damper's axis, whatever the nodes' orientation.
        card([number, 6, 1.0, 2, 0, 2.0], long=True),
        "$#               VOL                INER                 CID                  CA",
        # VOL: the oil column (piston area x stroke), so that the beam's mass is the
        # oil's; INER: that mass spread over the stroke, a rotational inertia that
        # only keeps the time step finite.
        card(
            [piston * stroke, density * piston * stroke * stroke**2 / 12.0, 0, 0.0],
            long=True,
        ),
        "*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM+",
        "$#               MID                  RO                  CO                   N"
        "                  P0                  PA                  AP                  KH",
        # CO (gas column length) only scales the gas term, which P0 = PA = 0 switches
        # off; it is set past the stroke so that CO - S never vanishes.
        card(
            [number, density, 10.0 * stroke, 1.0, 0.0, 0.0, piston, float(u.hydraulic_constant(location["k_h"]))],
            long=True,
        ),
        "$#              LCID                  FR                SCLF               CLEAR",
        card([number, 1.0, 1.0, 0.0], long=True),
        "*DEFINE_CURVE",
        "$#    LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP",
        card([number, 0, 1.0, 1.0, 0.0, 0.0, 0]),
        "$#                  deflection        orifice area",
    ]
    return lines + [_curve_point(u.distance(s), u.area(a)) for s, a in zip(deflection_m, area_m2)]


def _curve_point(abscissa: float, ordinate: float) -> str:
    return _long(float(abscissa)) + _long(float(ordinate))


def parse_keyword_text(text: str) -> list[dict]:
    """Read back what :func:`keyword_text` writes: per material ``mid``, ``ro``, ``co``,
    ``n``, ``p0``, ``pa``, ``ap``, ``kh``, ``lcid``, ``fr``, ``sclf``, ``clear``, and its
    curve as ``deflection`` and ``area`` arrays (in the file's units)."""
    cards = [line for line in text.splitlines() if line and not line.startswith("$")]
    materials, curves, i = [], {}, 0
    while i < len(cards):
        if cards[i] == "*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM+":
            one, two = (_split_fixed(cards[i + k], 20) for k in (1, 2))
            names = ("mid", "ro", "co", "n", "p0", "pa", "ap", "kh", "lcid", "fr", "sclf", "clear")
            material = dict(zip(names, [*one, *two]))
            material["mid"], material["lcid"] = int(material["mid"]), int(material["lcid"])
            materials.append(material)
            i += 3
        elif cards[i] == "*DEFINE_CURVE":
            lcid = int(_split_fixed(cards[i + 1], 10)[0])
            j = i + 2
            while j < len(cards) and not cards[j].startswith("*"):
                j += 1
            curves[lcid] = np.asarray([_split_fixed(line, 20) for line in cards[i + 2 : j]])
            i = j
        else:
            i += 1
    for material in materials:
        material["deflection"], material["area"] = curves[material["lcid"]].T
    return materials


def _split_fixed(line: str, width: int) -> list[float]:
    return [float(line[k : k + width]) for k in range(0, len(line), width)]
