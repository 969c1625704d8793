"""``helmetopt fit-pad``: fit a conventional pad's force law to measured drop tests, with
standard errors and correlations of the fitted parameters and a plot of the fit.

Each CSV is one drop (``time_s, accel_m_s2, force_N`` from first contact; other header
names through ``--columns``, times in ms and decelerations in g through ``--time-unit``
and ``--accel-unit``), filtered and integrated to the stroke as in the paper
(:mod:`helmetopt.io.drop_csv`); the fit is :func:`helmetopt.optimize.pad_fit.fit_pad`,
starting from the built-in helmet's pad of that technology.
"""

import argparse

from . import _progress
from ._common import emit, fail, positive_float

FIT_PARAMETERS = {
    "foam": ("plateau_stress_Pa", "yield_fraction", "densification_ratio", "return_fraction"),
    "cone": ("plateau_stress_Pa", "rise_fraction", "overshoot", "softening_fraction", "return_fraction"),
    "beam": ("plateau_stress_Pa", "rise_fraction", "hardening", "return_fraction"),
    "air": ("vent_coefficient_Pa_s2_m2", "column_ratio", "vent_onset_fraction"),
}
"""Pad -> the parameters fitted by default (the ones a drop test's force shows)."""
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
ACCEL_UNITS = {"m/s2": 1.0, "g": None}  # g: standard gravity, from helmetopt.constants


def _whole(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of steps, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"steps must be >= 0, got {value}")
    return value


def _columns(text: str) -> dict[str, str]:
    """``time_s=t,force_N=F`` -> ``{"time_s": "t", "force_N": "F"}``."""
    from ..io.drop_csv import COLUMNS

    mapping = {}
    for item in filter(None, text.split(",")):
        name, _, header = item.partition("=")
        if name.strip() not in COLUMNS or not header.strip():
            raise argparse.ArgumentTypeError(
                f"--columns takes NAME=HEADER with NAME in {', '.join(COLUMNS)}, got {item!r}"
            )
        mapping[name.strip()] = header.strip()
    return mapping


def register(commands) -> None:
    parser = commands.add_parser("fit-pad", help="fit a pad's force law to drop-test CSVs, with standard errors")
    parser.add_argument("csv", nargs="+", metavar="CSV", help="one drop test per file")
    parser.add_argument("--pad", choices=sorted(FIT_PARAMETERS), required=True, help="pad technology")
    parser.add_argument(
        "--speed",
        type=positive_float("speed", "m/s", "speed_m_s"),
        nargs="+",
        required=True,
        help="impact speed of each CSV [m/s], in order (one value: the same for all)",
    )
    parser.add_argument(
        "--stroke", type=positive_float("stroke", "m", "stroke_m"), required=True, help="pad stroke [m]"
    )
    parser.add_argument(
        "--area",
        type=positive_float("area", "m^2", "pad_area_m2"),
        help="loaded area of the tested piece [m^2] (default: the drop-test piece, 3.6e-3)",
    )
    parser.add_argument("--parameters", help="comma-separated parameters to fit (default: the pad's usual ones)")
    parser.add_argument("--columns", type=_columns, help="header names, e.g. time_s=t,accel_m_s2=a,force_N=F")
    parser.add_argument("--time-unit", choices=sorted(TIME_UNITS), default="s", help="unit of the time column")
    parser.add_argument("--accel-unit", choices=sorted(ACCEL_UNITS), default="m/s2", help="unit of the deceleration")
    parser.add_argument("--adam-steps", type=_whole, default=200, help="Adam warm-up steps")
    parser.add_argument("--lbfgs-steps", type=_whole, default=200, help="L-BFGS steps")
    parser.add_argument("--out", help="folder for fit.json and fit.png")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def _records(args) -> list:
    import numpy as np

    from ..constants import STANDARD_GRAVITY_M_S2
    from ..io.drop_csv import read_drop_csv, reconstruct_drop

    speeds = args.speed * len(args.csv) if len(args.speed) == 1 else args.speed
    if len(speeds) != len(args.csv):
        fail(f"--speed takes one value or one per CSV ({len(args.csv)}), got {len(args.speed)}")
    accel_scale = ACCEL_UNITS[args.accel_unit] or STANDARD_GRAVITY_M_S2
    records = []
    for path, speed in zip(args.csv, speeds):
        time, accel, force = read_drop_csv(path, args.columns)
        time = np.asarray(time) * TIME_UNITS[args.time_unit]
        records.append(reconstruct_drop(time, np.asarray(accel) * accel_scale, force, impact_speed_m_s=speed))
    return records


def run(args) -> int:
    import numpy as np

    from ..optimize.fit_uncertainty import fit_uncertainty
    from ..optimize.pad_fit import fit_pad
    from ..scenarios.helmets import single_pad
    from ..scenarios.pad_drop import DROP_PIECE_AREA_M2

    names = FIT_PARAMETERS[args.pad] if args.parameters is None else tuple(args.parameters.split(","))
    records = _records(args)
    start = single_pad(args.pad, DROP_PIECE_AREA_M2 if args.area is None else args.area, args.stroke)
    samples = [record.force_samples() for record in records]
    with _progress.phase(f"fit-pad: fitting {', '.join(names)} to {len(records)} drop(s)"):
        fit = fit_pad(start, samples, names, args.adam_steps, args.lbfgs_steps)
        uncertainty = fit_uncertainty(fit, samples)
    pairs = uncertainty.unidentifiable_pairs()
    for a, b, r in pairs:
        _progress.say(f"fit-pad: warning: {a} and {b} are nearly unidentifiable from these drops (r = {r:+.3f})")
    payload = {
        "pad": args.pad,
        "csv": list(args.csv),
        "fitted": {
            name: {
                "value": float(fit.values[name]),
                "start": float(getattr(start, name)),
                "standard_error": float(uncertainty.standard_error[i]),
                "relative_error": float(uncertainty.relative_error[i]),
            }
            for i, name in enumerate(names)
        },
        "correlation": np.asarray(uncertainty.correlation).tolist(),
        "nearly_unidentifiable": [{"a": a, "b": b, "r": r} for a, b, r in pairs],
        "loss": float(fit.loss),
        "area_m2": float(start.area_m2),
        "max_stroke_m": float(start.max_stroke_m),
    }
    if args.out:
        payload |= _write(args.out, payload, records, fit.pad)
    emit(payload, args.json, _render)
    return 0


def _write(out: str, payload: dict, records, pad) -> dict:
    import json
    from pathlib import Path

    import jax
    import numpy as np

    from ..io.plots import plot_pad_fit

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    traces = []
    for record in records:
        model = record.filtered(jax.vmap(pad.force_N)(record.stroke_m, record.stroke_rate_m_s))
        traces.append(
            (np.asarray(record.time_s), np.asarray(record.stroke_m), np.asarray(record.force_N), np.asarray(model))
        )
    plot_pad_fit(folder / "fit.png", traces, payload["pad"])
    (folder / "fit.json").write_text(json.dumps(payload, indent=2) + "\n")
    return {"fit_file": str(folder / "fit.json"), "plot_file": str(folder / "fit.png")}


def _render(p: dict) -> str:
    lines = [f"fit-pad: {p['pad']} pad on {len(p['csv'])} drop(s), normalised loss {p['loss']:.4g}"]
    for name, f in p["fitted"].items():
        lines.append(
            f"  {name:28s} {f['value']:.5g} +- {f['standard_error']:.2g} ({100 * f['relative_error']:.1f} %), "
            f"start {f['start']:.5g}"
        )
    for pair in p["nearly_unidentifiable"]:
        lines.append(f"  WARNING: {pair['a']} and {pair['b']} correlated r = {pair['r']:+.3f}")
    if "fit_file" in p:
        lines.append(f"  wrote {p['fit_file']} and {p['plot_file']}")
    return "\n".join(lines)
