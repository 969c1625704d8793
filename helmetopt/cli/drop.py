"""``helmetopt drop``: one head dropped onto one pad (a built-in pad, the damper of a
saved design at one of its locations, or one damper of a liner design)."""

from ..constants import HEADS
from . import _progress
from ._common import emit, fail, plot_folder, positive_float
from ._drops import design_file_pad, head_parameters, pick_damper, simulate_drop

PADS = {
    "liquid": "fluid damper with the paper's constant-force orifice schedule",
    "foam": "crushable foam (rate-dependent, densifying)",
    "cone": "buckling cones",
    "air": "vented air damper",
    "beam": "buckling beams",
}

PLOT_FILE = "drop.png"


def register(commands) -> None:
    parser = commands.add_parser("drop", help="simulate a head dropped onto a pad")
    parser.add_argument(
        "--head",
        choices=sorted(HEADS),
        help="head model (default: with --design, the head the design was optimised on, read from the config it "
        "records: a drop design's [scenario] head, a matrix design's sizing head thim-ap; else rigid); the head "
        "used is named on stderr and under 'head' in --json",
    )
    parser.add_argument(
        "--pad",
        type=pad_name,
        default="liquid",
        metavar="PAD",
        help=f"pad model ({', '.join(sorted(PADS))}) or a fit.json of fit-pad (its fitted pad law; --stroke and "
        "--area default to the tested piece's)",
    )
    parser.add_argument(
        "--speed", type=positive_float("speed", "m/s", "speed_m_s"), required=True, help="impact speed [m/s]"
    )
    parser.add_argument(
        "--stroke", type=positive_float("stroke", "m", "stroke_m"), help="pad stroke D [m] (required without --design)"
    )
    parser.add_argument(
        "--mass", type=positive_float("mass", "kg", "mass_kg"), help="rigid head mass [kg] (default 4.54)"
    )
    parser.add_argument(
        "--area",
        type=positive_float("area", "m^2", "pad_area_m2"),
        help="loaded area of a conventional pad [m^2] (default: the drop-test piece, 3.6e-3)",
    )
    parser.add_argument(
        "--design",
        metavar="DESIGN.json",
        help="drop onto this saved design's damper (its stroke and schedule), or a liner design's (with --damper)",
    )
    parser.add_argument("--location", help="the design's location to drop onto (needed when it has several)")
    parser.add_argument(
        "--damper",
        metavar="ID",
        help="drop onto this damper of a liner design (a per-location design is mapped onto the default liner "
        "first); the default head is then a rigid mass of one damper's share of the head",
    )
    parser.add_argument(
        "--plot", metavar="DIR", help=f"write {PLOT_FILE} (force, deceleration, brain-skull motion, force-stroke) here"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def pad_name(text: str) -> str:
    """argparse type: a built-in pad, or an existing file (a fit.json, read when used)."""
    import argparse
    from pathlib import Path

    if text in PADS or Path(text).is_file():
        return text
    raise argparse.ArgumentTypeError(
        f"invalid choice: {text!r} (choose from {', '.join(sorted(PADS))}, or give a fit.json of fit-pad)"
    )


def design_head(metadata: dict) -> tuple[str, float | None, str]:
    """``(head, rigid mass [kg] or None, why)``: the head a design was optimised on, from
    the configuration its file records (``metadata["config"]``): a drop design's
    ``[scenario] head`` (and mass), a matrix design's sizing head, THIM A-P (the head
    ``optimize`` draws its force_stroke.png with); the rigid head when none is recorded.
    A recorded scenario kind or head that is not known is refused (exit 2), never
    replaced by a default."""
    config = metadata.get("config")
    scenario = config.get("scenario") if isinstance(config, dict) else None
    if not isinstance(scenario, dict):
        return "rigid", None, "the design records no scenario; the default rigid head"
    if scenario.get("kind") not in ("drop", "matrix"):
        fail(f"the design records [scenario] kind {scenario.get('kind')!r}, not drop or matrix; give --head")
    if scenario["kind"] == "matrix":
        return "thim-ap", None, "the matrix design's sizing head (give --head thim-lr for a side impact)"
    head = scenario.get("head")
    if head not in HEADS:
        fail(f"the design records [scenario] head {head!r}, not one of {', '.join(HEADS)}; give --head")
    mass = scenario.get("rigid_mass_kg") if head == "rigid" else None
    return head, mass, "the head the drop design was optimised on"


def _head(args, design_metadata: dict | None, liner_damper: bool = False):
    """The head model, its name, and the record of how it was chosen (the JSON's
    ``head`` entry adds its parameters)."""
    from ..models.head import build_head

    if args.head is not None:
        name, mass, source, why = args.head, None, "--head", "given with --head"
    elif liner_damper:
        from ..io.liner_design import damper_share_mass_kg

        name, mass, source = "rigid", damper_share_mass_kg(), "damper"
        why = (
            f"one damper's share of the Hybrid III head ({mass:.4g} kg: A_e / A_engaged of 4.54 kg), the mass "
            "its region's schedule is sized for"
        )
    elif design_metadata is not None:
        name, mass, why = design_head(design_metadata)
        source = "design"
    else:
        name, mass, source, why = "rigid", None, "default", "the default"
    if args.mass is not None:
        if name != "rigid":
            fail(f"--mass {args.mass} applies to --head rigid only; THIM uses its published masses")
        mass = args.mass
    return build_head(name, mass), name, {"model": name, "source": source, "reason": why}


def _design_pad(args, design):
    """The fluid damper of ``--design`` (read: ``design``) at ``--location``, and that
    location's name."""
    for flag, value in (("--stroke", args.stroke), ("--area", args.area)):
        if value is not None:
            fail(f"{flag} {value:g} does not apply with --design: the design sets the damper")
    if args.pad != "liquid":
        fail(f"--design describes a fluid damper: use it with --pad liquid (the default), not {args.pad!r}")
    return design_file_pad(design, args.location)


def _liner(args, design):
    """The liner design whose damper ``drop`` falls onto (``design`` mapped when it is a
    per-location one and ``--damper`` is given), or None for a per-location drop."""
    from ..io.liner_design import LinerDesignFile, as_liner

    if design is None:
        if args.damper is not None:
            fail(f"--damper {args.damper} picks a damper of a liner design; give --design LINER.json")
        return None
    if not isinstance(design, LinerDesignFile) and args.damper is None:
        return None
    if args.location is not None:
        fail(
            f"--location {args.location}: give --damper ID for a liner design's dampers "
            "(a per-location design takes --location without --damper)"
        )
    return as_liner(design)


def _damper_pad(args, liner):
    """The fluid damper of ``--damper`` of a liner design, and its id."""
    for flag, value in (("--stroke", args.stroke), ("--area", args.area)):
        if value is not None:
            fail(f"{flag} {value:g} does not apply with --design: the design sets the damper")
    if args.pad != "liquid":
        fail(f"--design describes a fluid damper: use it with --pad liquid (the default), not {args.pad!r}")
    damper = pick_damper(liner, args.damper)
    return liner.damper_pad(damper), damper


def _pad(args, head, design):
    """The pad ``args`` describe, and the design location it comes from (or None)."""
    from ..io.pad_fit_file import read_pad_fit
    from ..models.pads.fluid import FluidDamper
    from ..scenarios.helmets import single_pad
    from ..scenarios.pad_drop import DROP_PIECE_AREA_M2

    if design is not None:
        return _design_pad(args, design)
    if args.location is not None:
        fail("--location picks a location of --design; give --design DESIGN.json")
    if args.pad not in PADS:  # a fit-pad file: its pad law, on the tested piece unless told otherwise
        return read_pad_fit(args.pad).pad(args.area, args.stroke), None
    if args.stroke is None:
        fail("--stroke is required (the pad's stroke D [m]), unless --design gives the damper")
    if args.pad == "liquid":
        if args.area is not None:
            fail("--area applies to the conventional pads; the liquid damper's force is set by its orifice")
        return FluidDamper.constant_force(head.total_mass_kg, args.stroke), None
    return single_pad(args.pad, DROP_PIECE_AREA_M2 if args.area is None else args.area, args.stroke), None


def run(args) -> int:
    from ..models.head import RigidHead
    from ._runs import read_checked_any_design

    if args.mass is not None and args.head not in (None, "rigid"):
        fail(f"--mass {args.mass} applies to --head rigid only; THIM uses its published masses")
    design = None if args.design is None else read_checked_any_design(args.design)
    liner = _liner(args, design)
    head, head_name, head_choice = _head(args, None if design is None else design.metadata, liner is not None)
    if liner is not None:
        pad, damper = _damper_pad(args, liner)
        location = None
    else:
        pad, location = _pad(args, head, design)
        damper = None
    folder = plot_folder(args.plot, (PLOT_FILE,))
    # After every check, so that bad input stays one line.
    _progress.say(f"drop: head {head_name} ({float(head.total_mass_kg):.3g} kg): {head_choice['reason']}")
    stroke_m = float(pad.max_stroke_m)
    pad_model = args.pad if args.pad in PADS else f"{type(pad).__name__} fitted in {args.pad}"
    technology = args.pad if args.pad in PADS else "fitted"
    summary = simulate_drop(head, pad, args.speed, f"drop-{head_name}-{technology}")
    rigid = isinstance(head, RigidHead)
    payload = {
        "speed_m_s": args.speed,
        "max_stroke_m": stroke_m,
        "peak_force_N": summary.peak_force_N,
        "constant_force_N": float(head.total_mass_kg * args.speed**2 / (2 * stroke_m)),
        "peak_accel_g": summary.peak_accel_g,
        "stroke_used_m": summary.stroke_used_m,
        "duration_s": summary.duration_s,
        "hic15": summary.hic15,
        "hic36": summary.hic36,
        "max_relative_displacement_m": None if rigid else summary.max_relative_displacement_m,
        "max_spring_deflection_m": None if rigid else summary.max_spring_deflection_m,
        "bottomed_out": summary.bottomed_out,
        "restitution": summary.restitution,
        "rebound_speed_m_s": summary.rebound_speed_m_s,
        "separated": summary.separated,
        "rebound_end_s": summary.rebound_end_s,
        "energy_J": {
            "initial": summary.initial_energy_J,
            "pad": summary.pad_work_J,
            "brain_dissipated": summary.brain_dissipated_J,
            "residual": summary.residual_energy_J,
        },
        "head": {**head_parameters(head), **head_choice},
        "pad": {"model": pad_model, **_pad_parameters(pad)},
        "design": None if args.design is None else _design_entry(args.design, location, liner, damper),
        "plot_file": None,
    }
    if folder is not None:
        payload["plot_file"] = str(_plot(folder, summary.history, payload, rigid))
    emit(payload, args.json, _render)
    return 0


def _plot(folder, history: dict, p: dict, rigid: bool):
    """Draw the drop into ``folder``/:data:`PLOT_FILE`; returns the file's path."""
    import numpy as np

    from ..io.plots import plot_drop

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / PLOT_FILE
    series = {name: np.asarray(values) for name, values in history.items()}
    plot_drop(
        path,
        series["time_s"],
        series["force_N"],
        series["head_accel_g"],
        series["stroke_m"],
        None if rigid else series["relative_displacement_m"],
        p["constant_force_N"],
        f"{p['head']['model']} head at {p['speed_m_s']:g} m/s onto {_pad_words(p)}, "
        f"stroke {1e3 * p['max_stroke_m']:g} mm",
    )
    return path


def _design_entry(file: str, location, liner, damper) -> dict:
    """The JSON's ``design``: the file and the location, or the damper, its region and
    where it sits (head axes, from the head CG)."""
    if liner is None:
        return {"file": file, "location": location}
    entry = next(row for row in liner.dampers() if row["id"] == damper)
    return {
        "file": file,
        "location": None,
        "damper": damper,
        "region": entry["region"],
        "position_m": entry["position_m"],
        "axis": entry["axis"],
        "mapped_from_per_location_design": bool(liner.mapped_from),
    }


def _pad_parameters(pad) -> dict:
    """The pad's scalar parameters by field name (units in the names)."""
    return {name: value for name, value in vars(pad).items() if hasattr(value, "shape") and value.shape == ()}


def _pad_words(p: dict) -> str:
    if p["design"] is None:
        return f"{p['pad']['model']} pad"
    if p["design"].get("damper") is not None:
        return f"damper {p['design']['damper']} (region {p['design']['region']}) of {p['design']['file']}"
    return f"design {p['design']['file']} at location {p['design']['location']}"


def _restitution_line(p: dict) -> str:
    if p["restitution"] is None:
        return "  restitution           n/a (the rebound solve failed)"
    rebound = f"rebound {p['rebound_speed_m_s']:.3f} m/s, {_rebound_when(p)}"
    return f"  restitution           {p['restitution']:.4f}  ({rebound})"


def _rebound_when(p: dict) -> str:
    if p["separated"]:
        return f"separated at {p['rebound_end_s'] * 1e3:.2f} ms"
    return f"never separated: speed at the end of the run, {p['rebound_end_s'] * 1e3:.0f} ms"


def _render(p: dict) -> str:
    lines = [
        f"drop: {p['head']['model']} head at {p['speed_m_s']} m/s onto {_pad_words(p)}, stroke {p['max_stroke_m']:g} m",
        f"  peak force            {p['peak_force_N']:.1f} N  (constant-force level {p['constant_force_N']:.1f} N)",
        f"  peak acceleration     {p['peak_accel_g']:.2f} g",
        f"  stroke used           {p['stroke_used_m'] * 1e3:.2f} mm{'  BOTTOMED OUT' if p['bottomed_out'] else ''}",
        f"  impact duration       {p['duration_s'] * 1e3:.2f} ms",
        f"  HIC15 / HIC36         {p['hic15']:.1f} / {p['hic36']:.1f}",
        _restitution_line(p),
    ]
    if p["max_relative_displacement_m"] is not None:
        lines.append(f"  max brain-skull disp. {p['max_relative_displacement_m'] * 1e3:.3f} mm")
    e = p["energy_J"]
    lines.append(
        f"  energy [J]            initial {e['initial']:.2f} = pad {e['pad']:.2f} "
        f"+ brain {e['brain_dissipated']:.3f} + residual {e['residual']:.3f}"
    )
    return "\n".join(lines)
