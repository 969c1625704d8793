"""``helmetopt drop``: one head dropped onto one pad."""

import equinox as eqx

from ..models.head import HEADS, RigidHead, build_head
from ..models.pads.fluid import FluidDamper
from ..scenarios.drop import DropImpact, summarise
from ..scenarios.helmets import single_pad
from ..scenarios.pad_drop import DROP_PIECE_AREA_M2
from ._common import EXIT_SOLVER_FAILURE, emit, fail, positive_float

PADS = {
    "liquid": "fluid damper with the paper's constant-force orifice schedule",
    "foam": "crushable foam (rate-dependent, densifying)",
    "cone": "buckling cones",
    "air": "vented air damper",
    "beam": "buckling beams",
}


def register(commands) -> None:
    parser = commands.add_parser("drop", help="simulate a head dropped onto a pad")
    parser.add_argument("--head", choices=sorted(HEADS), default="rigid", help="head model")
    parser.add_argument("--pad", choices=sorted(PADS), default="liquid", help="pad model")
    parser.add_argument("--speed", type=positive_float("speed", "m/s"), required=True, help="impact speed [m/s]")
    parser.add_argument("--stroke", type=positive_float("stroke", "m"), required=True, help="pad stroke D [m]")
    parser.add_argument("--mass", type=positive_float("mass", "kg"), help="rigid head mass [kg] (default 4.54)")
    parser.add_argument(
        "--area",
        type=positive_float("area", "m^2"),
        help=f"loaded area of a conventional pad [m^2] (default {DROP_PIECE_AREA_M2}, the drop-test piece)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def head_parameters(head) -> dict:
    """The parameters used, with units in their names, so a result can be reproduced."""
    if isinstance(head, RigidHead):
        return {"skull_mass_kg": head.mass_kg, "brain_mass_kg": 0.0}
    return {
        "skull_mass_kg": head.skull_mass_kg,
        "brain_mass_kg": head.brain_mass_kg,
        "k1_N_m": head.k1_N_m,
        "c1_N_s_m": head.c1_N_s_m,
        "c2_N_s_m": head.c2_N_s_m,
    }


def run(args) -> int:
    if args.mass is not None and args.head != "rigid":
        fail(f"--mass {args.mass} applies to --head rigid only; THIM uses its published masses")
    head = build_head(args.head, args.mass)
    if args.pad == "liquid":
        if args.area is not None:
            fail("--area applies to the conventional pads; the liquid damper's force is set by its orifice")
        pad = FluidDamper.constant_force(head.total_mass_kg, args.stroke)
    else:
        pad = single_pad(args.pad, DROP_PIECE_AREA_M2 if args.area is None else args.area, args.stroke)
    summary = eqx.filter_jit(lambda sim, v: summarise(sim.simulate(v)))(DropImpact(head, pad), args.speed)
    if not bool(summary.solver_succeeded):
        fail("the ODE solver failed (step limit reached); no result was produced", EXIT_SOLVER_FAILURE)
    if not bool(summary.impact_ended):
        fail("the head did not stop within the 1 s horizon; no result was produced", EXIT_SOLVER_FAILURE)
    rigid = isinstance(head, RigidHead)
    payload = {
        "speed_m_s": args.speed,
        "max_stroke_m": args.stroke,
        "peak_force_N": summary.peak_force_N,
        "constant_force_N": head.total_mass_kg * args.speed**2 / (2 * args.stroke),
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
        "head": {**head_parameters(head), "model": args.head},
        "pad": {"model": args.pad, **_pad_parameters(pad)},
    }
    emit(payload, args.json, _render)
    return 0


def _pad_parameters(pad) -> dict:
    """The pad's scalar parameters by field name (units in the names)."""
    return {name: value for name, value in vars(pad).items() if hasattr(value, "shape") and value.shape == ()}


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
        f"drop: {p['head']['model']} head at {p['speed_m_s']} m/s "
        f"onto {p['pad']['model']} pad, stroke {p['max_stroke_m']} m",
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
