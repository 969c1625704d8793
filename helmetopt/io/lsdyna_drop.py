"""A complete LS-DYNA deck of one damper's drop test: the benchtop check of a single
damper (a rigid mass dropped onto it), beside helmetopt's own prediction of that drop.

The model is two nodes on the global z axis: the base (node 1 of the beam) at the origin,
fixed in all six DOF by ``*BOUNDARY_SPC_NODE``, and the moving node (node 2) at twice the
damper's stroke, so that it cannot reach the base while the orifice curve (held at its
floor to twice the stroke, :func:`helmetopt.io.lsdyna.schedule_curve`) is defined. The
moving node keeps only its z translation; it carries an ``*ELEMENT_MASS`` and starts
with ``*INITIAL_VELOCITY_NODE`` of the drop speed toward the base (-z). The damper is the
discrete beam, material and curve of :func:`helmetopt.io.lsdyna.keyword_text` joining
them (``*ELEMENT_BEAM``), with a third, fixed node off the axis as the beam's
orientation node. There is no gravity and no bottoming-out contact, as in helmetopt's
``DropImpact`` of a rigid head, whose prediction (:func:`prediction_csv_text`) is the
comparison: a deck whose mass passes the stroke (the prediction's ``bottomed_out``) does
not model the pad's bottoming.

What the deck relies on from LS-DYNA's documentation (read, not run: no LS-DYNA is
available to this project, so the deck has never been run):

- a discrete beam's mass is RO x VOL of its section, independent of its length, and a
  nonzero VOL is required; its resultant forces are written to ``elout`` in the beam's
  local (r, s, t) axes (Ansys LS-DYNA knowledge base, "Discrete Beam"). We assume that
  mass is lumped half on each node, and give the mass element ``mass_kg`` less that half,
  so that the moving node carries ``mass_kg`` in all;
- ``*SECTION_BEAM`` with ELFORM 6 takes a second card ``VOL INER CID CA``, and
  ``*ELEMENT_BEAM`` is ``EID PID N1 N2 N3`` with N3 the orientation node (Altair's
  LS-DYNA input reference for ``*SECTION_BEAM`` and ``*ELEMENT_BEAM``);
- a ``+`` after a keyword's name selects the long format for that keyword alone: every
  field of its cards becomes 20 characters wide (Oasys PRIMER manual, "Long keyword
  format"). Every keyword here with a real in it is written so; the integer-only cards
  (``*BOUNDARY_SPC_NODE``, ``*DATABASE_HISTORY_*``, the curve header) keep their
  standard 10-character fields.

There is no ``*CONTROL_TIMESTEP``: LS-DYNA's own stable-step estimate for the discrete
beam and its default scale factor apply; the output intervals are set by
:data:`OUTPUT_SAMPLES`, not by the step.

IDs: with offset N, the damper's PID = SECID = MID = LCID = N + 1 (as the include's
first location), nodes N + 1 (base), N + 2 (moving), N + 3 (orientation), beam element
N + 1 and mass element N + 2 (:class:`DeckIds`). No sets are used.
"""

import csv
import dataclasses
import io

import numpy as np

from .._schema import require_identifier
from .._validate import InputError, require_choice, require_positive
from .lsdyna import UNIT_SYSTEMS, beam_mass_kg, card, check_id_offset, damper_lines

ID_COUNT = 3
"""IDs above the offset that a drop deck uses (nodes N + 1 .. N + 3)."""
TERMINATION_FACTOR = 1.5
TERMINATION_MARGIN_S = 1e-3
"""The deck runs to ``TERMINATION_FACTOR`` x the predicted impact duration plus this [s],
so that LS-DYNA's stop, a little later or earlier than helmetopt's, is inside the run."""
OUTPUT_SAMPLES = 1000
"""Output intervals of ``elout``, ``nodout`` and ``glstat`` per run."""
PREDICTION_COLUMNS = ("time_s", "stroke_m", "force_N", "head_accel_g")
"""Columns of the prediction CSV (SI, units in the names): fields of ``DropTrajectory``."""


@dataclasses.dataclass(frozen=True)
class DeckIds:
    """The IDs a drop deck with ``offset`` uses (see the module docstring)."""

    offset: int

    @property
    def damper(self) -> int:
        """PID = SECID = MID = LCID of the damper."""
        return self.offset + 1

    @property
    def base_node(self) -> int:
        return self.offset + 1

    @property
    def mass_node(self) -> int:
        return self.offset + 2

    @property
    def orientation_node(self) -> int:
        return self.offset + 3

    @property
    def beam_element(self) -> int:
        return self.offset + 1

    @property
    def mass_element(self) -> int:
        return self.offset + 2

    def as_dict(self) -> dict:
        names = ("damper", "base_node", "mass_node", "orientation_node", "beam_element", "mass_element")
        return {name: getattr(self, name) for name in names}


def termination_time_s(duration_s: float) -> float:
    """The deck's termination time [s] for a predicted impact duration [s]."""
    return TERMINATION_FACTOR * float(duration_s) + TERMINATION_MARGIN_S


def node_mass_kg(location: dict, mass_kg: float) -> float:
    """The ``*ELEMENT_MASS`` [kg] that makes the moving node carry ``mass_kg`` with half
    the damper beam's mass on it."""
    element = float(mass_kg) - 0.5 * beam_mass_kg(location)
    if element <= 0:
        raise InputError(
            f"mass {mass_kg!r} kg is not above half the damper's own mass ({0.5 * beam_mass_kg(location):.4g} kg); "
            "give a heavier --mass"
        )
    return element


def drop_deck_text(
    location: dict, speed_m_s: float, mass_kg: float, termination_s: float, units: str = "SI", id_offset: int = 0
) -> str:
    """The complete ``.k`` deck of ``mass_kg`` [kg] dropped at ``speed_m_s`` [m/s] onto
    the damper of this design.json location, run to ``termination_s`` [s], in the
    chosen unit system, with IDs above ``id_offset``."""
    require_choice("unit system", units, UNIT_SYSTEMS)
    require_identifier("LS-DYNA deck: location name", location["name"])
    require_positive("drop speed [m/s]", speed_m_s)
    require_positive("mass [kg]", mass_kg)
    require_positive("termination time [s]", termination_s)
    check_id_offset(id_offset, ID_COUNT)
    u, ids = UNIT_SYSTEMS[units], DeckIds(id_offset)
    length = float(u.distance(2.0 * float(location["max_stroke_m"])))
    interval = float(u.duration(termination_s / OUTPUT_SAMPLES))
    fixed, axial = [1, 1, 1, 1, 1, 1], [1, 1, 0, 1, 1, 1]
    lines = [
        "*KEYWORD",
        "*TITLE",
        f"helmetopt drop: {mass_kg:g} kg at {speed_m_s:g} m/s onto damper {location['name']}"[:80],
        f"$ units ({u.name}): {u.header}",
        f"$ IDs: {', '.join(f'{name} {value}' for name, value in ids.as_dict().items())}",
        "$ no gravity, no bottoming contact: compare with the prediction CSV written beside this deck",
        "*CONTROL_TERMINATION+",
        "$#            ENDTIM              ENDCYC               DTMIN              ENDENG              ENDMAS",
        card([float(u.duration(termination_s)), 0, 0.0, 0.0, 0.0], long=True),
        "*DATABASE_ELOUT+",
        "$#                DT              BINARY",
        card([interval, 1], long=True),
        "*DATABASE_NODOUT+",
        "$#                DT              BINARY",
        card([interval, 1], long=True),
        "*DATABASE_GLSTAT+",
        "$#                DT              BINARY",
        card([interval, 1], long=True),
        "*DATABASE_HISTORY_BEAM",
        "$#     ID1",
        card([ids.beam_element]),
        "*DATABASE_HISTORY_NODE",
        "$#     ID1       ID2",
        card([ids.mass_node, ids.base_node]),
        "*NODE+",
        "$#               NID                   X                   Y                   Z                  TC"
        "                  RC",
        card([ids.base_node, 0.0, 0.0, 0.0, 0, 0], long=True),
        card([ids.mass_node, 0.0, 0.0, length, 0, 0], long=True),
        card([ids.orientation_node, length, 0.0, 0.0, 0, 0], long=True),
        "*ELEMENT_BEAM+",
        "$#               EID                 PID                  N1                  N2                  N3",
        card([ids.beam_element, ids.damper, ids.base_node, ids.mass_node, ids.orientation_node], long=True),
        "*ELEMENT_MASS+",
        "$#               EID                 NID                MASS                 PID",
        card([ids.mass_element, ids.mass_node, float(u.lumped_mass(node_mass_kg(location, mass_kg))), 0], long=True),
        "*INITIAL_VELOCITY_NODE+",
        "$#               NID                  VX                  VY                  VZ                 VXR"
        "                 VYR                 VZR",
        card([ids.mass_node, 0.0, 0.0, -float(u.velocity(speed_m_s)), 0.0, 0.0, 0.0], long=True),
        "*BOUNDARY_SPC_NODE",
        "$#     NID       CID      DOFX      DOFY      DOFZ     DOFRX     DOFRY     DOFRZ",
        card([ids.base_node, 0, *fixed]),
        card([ids.mass_node, 0, *axial]),
        card([ids.orientation_node, 0, *fixed]),
        *damper_lines(u, location, ids.damper),
        "*END",
    ]
    return "\n".join(lines) + "\n"


def prediction_csv_text(history: dict) -> str:
    """helmetopt's prediction of the drop as CSV: the :data:`PREDICTION_COLUMNS` of a
    drop's time histories (SI), each value written so that it reads back exactly."""
    columns = [np.asarray(history[name], dtype=float) for name in PREDICTION_COLUMNS]
    for name, column in zip(PREDICTION_COLUMNS, columns):
        if not np.all(np.isfinite(column)):
            row = int(np.argmax(~np.isfinite(column)))
            raise InputError(f"prediction CSV: {name} is {column[row]} at row {row}; the simulation failed")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(PREDICTION_COLUMNS)
    writer.writerows([repr(float(value)) for value in row] for row in zip(*columns))
    return buffer.getvalue()
