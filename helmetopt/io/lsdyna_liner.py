"""LS-DYNA keyword export of a liner design: the helmet's dampers at their positions, as an
include for an FE helmet model.

Each damper is one discrete beam (``*SECTION_BEAM`` ELFORM 6; ``*ELEMENT_BEAM`` ``EID PID
N1 N2 N3``) of material ``*MAT_HYDRAULIC_GAS_DAMPER_DISCRETE_BEAM`` (MAT_070; LS-DYNA
Keyword User's Manual vol. II, *MAT_070, cards ``MID RO CO N P0 PA AP KH`` and ``LCID FR
SCLF CLEAR``; LS-DYNA Theory Manual, Material Model 70, eq. 19.70.1, ``F = SCLF {KH
(V/a0)^2 + [P0 (CO/(CO-S))^N - PA] AP}``, where S is the element's deflection and V the
relative velocity across it; "this material can be used only as a discrete beam
element"), with the gas terms off (``P0 = PA = 0``) as in :mod:`helmetopt.io.lsdyna`,
whose cards these are. Its node N1 sits at the damper's head point and N2 at the point
``length`` along its axis (the shell's side: tie or merge it to the FE shell), N3 off
the axis orients the beam's local s axis.

Shared per region: the dampers of a region are identical (one schedule, k_h, stroke and
piston), so each region has one ``*SECTION_BEAM``, one ``*MAT_070`` and one orifice
curve ``*DEFINE_CURVE`` (area a0 vs deflection S, sampled from the simulation's own
interpolant and held at its floor to twice the stroke); each damper has its own
``*PART`` (named after it, so that LS-DYNA reports its forces by part), which points at
its region's section and material.

IDs with offset N, for ``n`` dampers and ``R`` regions (each kind of ID is its own name
space in LS-DYNA, but they never overlap here either way within a kind):

- region ``r`` (0-based, the file's order): SECID = MID = LCID = N + 1 + r;
- damper ``k`` (0-based): PID = EID = N + 1 + k, nodes N + 3k + 1 (N1, head),
  N + 3k + 2 (N2, shell) and N + 3k + 3 (N3, orientation).

Positions are head axes (SAE J211, x forward, y left, z up) from the head CG: place the
include's coordinates in the FE model's head frame (``*INCLUDE_TRANSFORM``, or move the
model).
"""

import dataclasses

import numpy as np

from .._schema import require_identifier
from .._validate import InputError, require_choice, require_positive
from .liner_design import LinerDesignFile
from .lsdyna import UNIT_SYSTEMS, card, check_id_offset, material_lines, part_lines

NODES_PER_DAMPER = 3


@dataclasses.dataclass(frozen=True)
class LinerIds:
    """The IDs of a liner include with ``offset`` (see the module docstring)."""

    offset: int
    num_dampers: int
    num_regions: int

    def region(self, r: int) -> int:
        """SECID = MID = LCID of region ``r``."""
        return self.offset + 1 + r

    def damper(self, k: int) -> int:
        """PID = EID of damper ``k``."""
        return self.offset + 1 + k

    def nodes(self, k: int) -> tuple[int, int, int]:
        """Nodes N1 (head), N2 (shell), N3 (orientation) of damper ``k``."""
        first = self.offset + NODES_PER_DAMPER * k + 1
        return first, first + 1, first + 2

    @property
    def count(self) -> int:
        """IDs above the offset the include uses, in its widest kind (nodes)."""
        return max(NODES_PER_DAMPER * self.num_dampers, self.num_regions)


def orientation_direction(axis: np.ndarray) -> np.ndarray:
    """A unit vector normal to ``axis``: the direction of the beam's N3 from N1 (head
    axes), from the coordinate axis least aligned with it."""
    axis = np.asarray(axis, dtype=float)
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    normal = np.cross(axis, helper)
    return normal / np.linalg.norm(normal)


def liner_keyword_text(liner: LinerDesignFile, length_m: float, units: str = "SI", id_offset: int = 0) -> str:
    """The ``.k`` include of every damper of ``liner`` in the chosen unit system, with
    IDs above ``id_offset`` (:class:`LinerIds`), each damper's beam ``length_m`` [m]
    long from its head point along its axis (longer than every region's stroke)."""
    require_choice("unit system", units, UNIT_SYSTEMS)
    require_positive("damper length [m]", length_m)
    regions = liner.regions()
    longest = max(region["max_stroke_m"] for region in regions)
    if length_m <= longest:
        raise InputError(
            f"damper length {length_m:g} m is not longer than the longest stroke, {longest:g} m; give a longer one"
        )
    dampers = liner.dampers()
    ids = LinerIds(id_offset, len(dampers), len(regions))
    check_id_offset(id_offset, ids.count)
    u = UNIT_SYSTEMS[units]
    for damper in dampers:
        require_identifier("LS-DYNA deck: damper id", damper["id"])
    lines = [
        "*KEYWORD",
        f"$ helmetopt liner design: {len(dampers)} MAT_070 dampers (hydraulic only, P0 = PA = 0) in "
        f"{len(regions)} region(s)",
        f"$ units ({u.name}): {u.header}",
        "$ coordinates: head axes (x forward, y left, z up) from the head CG; N1 head, N2 shell, N3 orientation",
        f"$ IDs: region r SECID = MID = LCID = {id_offset} + 1 + r; damper k PID = EID = {id_offset} + 1 + k, "
        f"nodes {id_offset} + 3k + 1..3",
    ]
    for r, region in enumerate(regions):
        require_identifier("LS-DYNA deck: region name", region["name"])
        stroke = float(u.distance(region["max_stroke_m"]))
        lines.append(f"$ region {region['name']}: stroke {stroke!r}")
        try:
            lines += material_lines(u, region, ids.region(r))
        except InputError as error:
            raise InputError(f"LS-DYNA deck, region {region['name']}: {error}") from None
    region_of = {region["name"]: r for r, region in enumerate(regions)}
    nodes, beams = [], []
    for k, damper in enumerate(dampers):
        lines += part_lines(
            f"helmetopt damper {damper['id']} (region {damper['region']})",
            ids.damper(k),
            ids.region(region_of[damper["region"]]),
        )
        head = np.asarray(damper["position_m"], dtype=float)
        axis = np.asarray(damper["axis"], dtype=float)
        ends = (head, head + length_m * axis, head + length_m * orientation_direction(axis))
        for node, point in zip(ids.nodes(k), ends):
            nodes.append(card([node, *(float(c) for c in u.distance(point)), 0, 0], long=True))
        beams.append(card([ids.damper(k), ids.damper(k), *ids.nodes(k)], long=True))
    lines += [
        "*NODE+",
        "$#               NID                   X                   Y                   Z                  TC"
        "                  RC",
        *nodes,
        "*ELEMENT_BEAM+",
        "$#               EID                 PID                  N1                  N2                  N3",
        *beams,
        "*END",
    ]
    return "\n".join(lines) + "\n"
