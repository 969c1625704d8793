"""``helmetopt export-lsdyna``: a design.json as a self-contained LS-DYNA include of
MAT_070 discrete-beam parts and their orifice curves (a liner design: every damper at its
position, :mod:`helmetopt.io.lsdyna_liner`), or (``--drop SPEED``) a complete deck of one
damper's drop test beside helmetopt's prediction of that drop."""

from pathlib import Path

from ._common import LazyChoices, emit, fail, positive_float

PREDICTION_SUFFIX = "_prediction.csv"
"""The prediction CSV is written beside the deck: ``deck.k`` -> ``deck_prediction.csv``."""


def register(commands) -> None:
    parser = commands.add_parser("export-lsdyna", help="write a design as an LS-DYNA keyword file (MAT_070)")
    parser.add_argument(
        "design",
        type=Path,
        help="design.json written by 'helmetopt optimize', or a liner design ('helmetopt liner-design'): all its "
        "dampers at their positions",
    )
    parser.add_argument("-o", "--output", type=Path, required=True, help="keyword file to write, e.g. damper.k")
    parser.add_argument(
        "--units",
        choices=LazyChoices("helmetopt.io.lsdyna", "UNIT_SYSTEMS"),
        metavar="UNITS",
        default="SI",
        help="unit system: %(choices)s (default SI)",
    )
    parser.add_argument(
        "--id-offset",
        type=int,
        metavar="N",
        help="IDs start above N: PID = SECID = MID = LCID of the first location is N + 1, the others follow; "
        "a --drop deck's nodes and elements too (default 0; all must fit the keyword's 8-digit ID fields)",
    )
    parser.add_argument(
        "--first-id", type=int, metavar="N", help="the first location's ID: the same as --id-offset N-1 (default 1)"
    )
    parser.add_argument(
        "--drop",
        metavar="SPEED",
        type=positive_float("--drop speed", "m/s", "speed_m_s"),
        help="write a complete drop deck instead: --mass dropped at SPEED [m/s] onto one location's damper, "
        f"and helmetopt's prediction beside it (DECK{PREDICTION_SUFFIX})",
    )
    parser.add_argument(
        "--location", metavar="L", help="with --drop: the design's location (needed when it has several)"
    )
    parser.add_argument(
        "--damper",
        metavar="ID",
        help="with --drop: this damper of a liner design (a per-location design is mapped onto the default liner "
        "first); the default --mass is then one damper's share of the head",
    )
    parser.add_argument(
        "--damper-length",
        metavar="M",
        type=positive_float("--damper-length", "m", "stroke_m"),
        help="a liner design's dampers: beam length [m] from the head point along the axis to the shell node "
        "(default: the 3-D model's liner and shell thickness, 0.045, ASSUMED in nfl_impactor3d.toml)",
    )
    parser.add_argument(
        "--mass",
        metavar="KG",
        type=positive_float("--mass", "kg", "mass_kg"),
        help="with --drop: dropped mass [kg] (default 4.54)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    parser.add_argument("--json", action="store_true", help="print one JSON object (files, units, IDs)")
    parser.set_defaults(run=run)


def _id_offset(args) -> int:
    """``--id-offset``, or ``--first-id`` as the offset below it; both is an error."""
    if args.id_offset is not None and args.first_id is not None:
        fail(f"--first-id {args.first_id} and --id-offset {args.id_offset} both set the IDs; give one")
    if args.first_id is not None:
        if args.first_id < 1:
            fail(f"--first-id {args.first_id}: the first ID must be a whole number >= 1")
        return args.first_id - 1
    return 0 if args.id_offset is None else args.id_offset


def _check_output(output: Path, design: Path, force: bool, flag: str = "-o") -> None:
    if output.exists() and design.exists() and output.resolve() == design.resolve():
        fail(f"{flag} {output} is the design file itself; give another output path")
    if output.is_dir():
        fail(f"{flag} {output} is a folder; give a file path such as {output / 'damper.k'}")
    if output.exists() and not force:
        fail(f"{output} exists; use --force to overwrite it, or give another -o")
    if not output.parent.is_dir():
        fail(f"{flag} {output}: folder {output.parent} does not exist; create it first")


def run(args) -> int:
    from .._atomic import write_text_atomic
    from ..io.liner_design import LinerDesignFile
    from ..io.lsdyna import UNIT_SYSTEMS, keyword_text
    from ._runs import read_checked_any_design

    _check_output(args.output, args.design, args.force)
    offset = _id_offset(args)
    design = read_checked_any_design(args.design)
    liner = isinstance(design, LinerDesignFile)
    if args.damper_length is not None and (not liner or args.drop is not None):
        fail(f"--damper-length {args.damper_length:g} applies to a liner design's include (no --drop)")
    if args.drop is not None:
        return _run_drop(args, offset, design)
    for flag, value in (("--location", args.location), ("--mass", args.mass), ("--damper", args.damper)):
        if value is not None:
            fail(f"{flag} {value} applies to a drop deck only; add --drop SPEED")
    if liner:
        return _run_liner(args, offset, design)
    locations = design.locations()
    write_text_atomic(args.output, keyword_text(locations, args.units, offset))
    payload = {
        **_common_payload(args, UNIT_SYSTEMS),
        "first_id": offset + 1,
        "last_id": offset + len(locations),
        # One ID per location serves its part, section, material and curve (keyword_text).
        "locations": [
            {"name": location["name"], "pid": number, "secid": number, "mid": number, "lcid": number}
            for number, location in enumerate(locations, start=offset + 1)
        ],
    }
    emit(payload, args.json, _render)
    return 0


def _common_payload(args, unit_systems) -> dict:
    return {
        "output_file": str(args.output),
        "design_file": str(args.design),
        "units": args.units,
        "unit_system": unit_systems[args.units].header,
    }


def _run_liner(args, offset: int, liner) -> int:
    """A liner design's include: every damper at its position (:mod:`helmetopt.io.lsdyna_liner`)."""
    from .._atomic import write_text_atomic
    from ..io.lsdyna import UNIT_SYSTEMS
    from ..io.lsdyna_liner import LinerIds, liner_keyword_text
    from ..scenarios.impactor3d_build import load_impactor3d_data

    length = args.damper_length
    if length is None:
        length = float(load_impactor3d_data()["shell"]["liner_and_shell_m"])
    write_text_atomic(args.output, liner_keyword_text(liner, length, args.units, offset))
    ids = LinerIds(offset, len(liner.damper_ids), len(liner.region_names))
    dampers = liner.dampers()
    payload = {
        **_common_payload(args, UNIT_SYSTEMS),
        "damper_length_m": length,
        "first_id": offset + 1,
        "last_id": offset + ids.count,
        # Per region one section, material and curve; per damper a part, a beam and 3 nodes.
        "regions": [
            {"name": name, "secid": ids.region(r), "mid": ids.region(r), "lcid": ids.region(r)}
            for r, name in enumerate(liner.region_names)
        ],
        "dampers": [
            {
                "id": row["id"],
                "region": row["region"],
                "pid": ids.damper(k),
                "eid": ids.damper(k),
                "nodes": ids.nodes(k),
            }
            for k, row in enumerate(dampers)
        ],
    }
    emit(payload, args.json, _render_liner)
    return 0


def _drop_target(args, design):
    """``(pad, location, name, default mass [kg] or None)`` of the drop deck: a liner
    design's ``--damper`` (a per-location design mapped when ``--damper`` is given), or
    a per-location design's ``--location``."""
    from ..io.liner_design import LinerDesignFile, as_liner, damper_share_mass_kg
    from ._drops import design_file_pad, pick_damper

    if isinstance(design, LinerDesignFile) or args.damper is not None:
        if args.location is not None:
            fail(f"--location {args.location}: a liner design's dampers are picked with --damper ID")
        liner = as_liner(design)
        damper = pick_damper(liner, args.damper)
        return liner.damper_pad(damper), liner.damper_location(damper), damper, damper_share_mass_kg()
    pad, name = design_file_pad(design, args.location)
    # The row that serves ``name`` (a one-location design serves every name).
    location = {**design.locations()[int(design.location_rows([name])[0])], "name": name}
    return pad, location, name, None


def _run_drop(args, offset: int, design) -> int:
    """The ``--drop`` deck and its prediction CSV (the drop ``helmetopt drop --design``
    simulates, through the same code)."""
    from .._atomic import write_text_atomic
    from ..io.lsdyna import UNIT_SYSTEMS, check_id_offset
    from ..io.lsdyna_drop import (
        ID_COUNT,
        DeckIds,
        drop_deck_text,
        node_mass_kg,
        prediction_csv_text,
        termination_time_s,
    )
    from ..models.head import build_head
    from ._drops import simulate_drop

    prediction = args.output.with_name(args.output.stem + PREDICTION_SUFFIX)
    _check_output(prediction, args.design, args.force, "prediction file")
    check_id_offset(offset, ID_COUNT)  # before the simulation: bad IDs fail at once
    pad, location, name, default_mass = _drop_target(args, design)
    head = build_head("rigid", args.mass if args.mass is not None else default_mass)
    mass_kg = float(head.mass_kg)
    element_kg = node_mass_kg(location, mass_kg)
    summary = simulate_drop(head, pad, args.drop, "drop-rigid-liquid")
    termination_s = termination_time_s(float(summary.duration_s))
    deck = drop_deck_text(location, args.drop, mass_kg, termination_s, args.units, offset)
    write_text_atomic(args.output, deck)
    write_text_atomic(prediction, prediction_csv_text(summary.history))
    ids = DeckIds(offset)
    payload = {
        **_common_payload(args, UNIT_SYSTEMS),
        "prediction_file": str(prediction),
        "location": None if default_mass is not None else name,
        "damper": name if default_mass is not None else None,
        "speed_m_s": args.drop,
        "mass_kg": mass_kg,
        "mass_element_kg": element_kg,
        "termination_s": termination_s,
        "duration_s": float(summary.duration_s),
        "peak_force_N": float(summary.peak_force_N),
        "stroke_used_m": float(summary.stroke_used_m),
        "bottomed_out": bool(summary.bottomed_out),
        "initial_energy_J": float(summary.initial_energy_J),
        "ids": ids.as_dict(),
    }
    emit(payload, args.json, _render_drop)
    return 0


def _render(p: dict) -> str:
    count = len(p["locations"])
    return f"wrote {p['output_file']} ({count} damper(s), IDs {p['first_id']}..{p['last_id']}, units {p['units']})"


def _render_liner(p: dict) -> str:
    return (
        f"wrote {p['output_file']} ({len(p['dampers'])} dampers in {len(p['regions'])} region(s), "
        f"IDs {p['first_id']}..{p['last_id']}, units {p['units']})"
    )


def _render_drop(p: dict) -> str:
    return (
        f"wrote {p['output_file']} ({p['mass_kg']:g} kg at {p['speed_m_s']:g} m/s onto damper "
        f"{p['location'] or p['damper']}, "
        f"to {p['termination_s'] * 1e3:.2f} ms, units {p['units']}) and {p['prediction_file']} "
        f"(predicted peak force {p['peak_force_N']:.1f} N, stroke used {p['stroke_used_m'] * 1e3:.2f} mm"
        f"{', BOTTOMED OUT: the deck has no bottoming contact' if p['bottomed_out'] else ''})"
    )
