"""LS-DYNA keyword export of a designed fluid damper (MAT_070, hydraulic only).

For each location: ``*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM`` with card 1
``MID RO CO N P0 PA AP KH`` and card 2 ``LCID FR SCLF CLEAR`` in 10-character fields,
and ``*DEFINE_CURVE`` of orifice area a0 vs element deflection S (docs/model.md section 3;
LS-DYNA Theory Manual eq. 19.70.1, ``F = SCLF {KH (V/a0)^2 + [P0 (CO/(CO-S))^N - PA] AP}``;
field layout as in ansys/pydyna). The gas terms are off: ``P0 = PA = 0``.
"""

import dataclasses

import numpy as np

from .._validate import require_choice
from ..models.pads.orifice import KnotOrifice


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


UNIT_SYSTEMS = {
    "SI": UnitSystem("SI", "length m, time s, mass kg, force N, KH kg m^3 (N s^2 m^2), area m^2", 1.0, 1.0, 1.0),
    "mm-ms-kg": UnitSystem("mm-ms-kg", "length mm, time ms, mass kg, force kN, KH kg mm^3, area mm^2", 1e3, 1e3, 1.0),
}

OIL_DENSITY_KG_M3 = 870.0
"""RO of the beam [kg/m^3]; discrete beams need a density, it does not enter the force."""
CURVE_POINTS = 101


def _field(value) -> str:
    """One 10-character field: integers as is, reals in the shortest form that fits."""
    if isinstance(value, (int, np.integer)):
        text = str(int(value))
    else:
        text = next(t for t in (f"{value:.6g}", f"{value:.4e}", f"{value:.3e}", f"{value:.2e}") if len(t) <= 10)
    if len(text) > 10:
        raise ValueError(f"{value!r} does not fit a 10-character LS-DYNA field")
    return text.rjust(10)


def _card(values) -> str:
    return "".join(_field(v) for v in values)


def schedule_curve(location: dict, points: int = CURVE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Deflection [m] and orifice area [m^2] of a design.json location, sampled densely
    over its stroke from the same monotone cubic the simulation uses, then held at the
    floor area to twice the stroke so that LS-DYNA never extrapolates the curve."""
    stroke = float(location["max_stroke_m"])
    knots = np.asarray(location["knot_stroke_m"], dtype=float)
    orifice = KnotOrifice.from_areas(knots / stroke, location["area_m2"])
    deflection = np.linspace(0.0, stroke, points)
    area = np.asarray([float(orifice.area_m2(s, stroke)) for s in deflection])
    return np.append(deflection, 2 * stroke), np.append(area, area[-1])


def keyword_text(locations: list[dict], units: str = "SI") -> str:
    """The ``.k`` file for these design.json locations in the chosen unit system."""
    require_choice("unit system", units, UNIT_SYSTEMS)
    u = UNIT_SYSTEMS[units]
    lines = [
        "*KEYWORD",
        "$ helmetopt fluid-damper design: MAT_070 hydraulic only (P0 = PA = 0), one per location",
        f"$ units ({u.name}): {u.header}",
    ]
    for number, location in enumerate(locations, start=1):
        deflection_m, area_m2 = schedule_curve(location)
        stroke = u.length * float(location["max_stroke_m"])
        lines += [
            f"$ location {location['name']}: stroke {stroke:.6g}, region {location.get('region', 0)}",
            "*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM",
            "$#     MID        RO        CO         N        P0        PA        AP        KH",
            # CO (gas column length) only scales the gas term, which P0 = PA = 0 switches
            # off; it is set past the stroke so that CO - S never vanishes.
            _card(
                [
                    number,
                    float(u.density(OIL_DENSITY_KG_M3)),
                    10.0 * stroke,
                    1.0,
                    0.0,
                    0.0,
                    float(u.area(location["piston_area_m2"])),
                    float(u.hydraulic_constant(location["k_h"])),
                ]
            ),
            "$#    LCID        FR      SCLF     CLEAR",
            _card([number, 1.0, 1.0, 0.0]),
            "*DEFINE_CURVE",
            "$#    LCID      SIDR       SFA       SFO      OFFA      OFFO    DATTYP",
            _card([number, 0, 1.0, 1.0, 0.0, 0.0, 0]),
            "$#                 deflection          orifice area",
        ]
        lines += [f"{u.length * s:20.10e}{a * u.length**2:20.10e}" for s, a in zip(deflection_m, area_m2)]
    lines.append("*END")
    return "\n".join(lines) + "\n"


def parse_keyword_text(text: str) -> list[dict]:
    """Read back what :func:`keyword_text` writes: per material ``mid``, ``kh``, ``ap``,
    ``p0``, ``pa``, ``lcid``, and its curve as ``deflection`` and ``area`` arrays
    (in the file's units). Used by the round-trip test and for checking exports."""
    cards = [line for line in text.splitlines() if line and not line.startswith("$")]
    materials, curves, i = [], {}, 0
    while i < len(cards):
        if cards[i] == "*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM":
            one, two = (_split_fixed(cards[i + k]) for k in (1, 2))
            materials.append(
                {
                    "mid": int(one[0]),
                    "ro": one[1],
                    "co": one[2],
                    "n": one[3],
                    "p0": one[4],
                    "pa": one[5],
                    "ap": one[6],
                    "kh": one[7],
                    "lcid": int(two[0]),
                    "fr": two[1],
                    "sclf": two[2],
                    "clear": two[3],
                }
            )
            i += 3
        elif cards[i] == "*DEFINE_CURVE":
            lcid = int(_split_fixed(cards[i + 1])[0])
            j = i + 2
            while j < len(cards) and not cards[j].startswith("*"):
                j += 1
            points = np.asarray([[float(line[:20]), float(line[20:40])] for line in cards[i + 2 : j]])
            curves[lcid] = points
            i = j
        else:
            i += 1
    for material in materials:
        material["deflection"], material["area"] = curves[material["lcid"]].T
    return materials


def _split_fixed(line: str) -> list[float]:
    return [float(line[k : k + 10]) for k in range(0, len(line), 10)]
