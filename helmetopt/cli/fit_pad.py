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
DROPPED_MASS_KG = (1.0, 25.0)
"""Plausible dropped mass [kg], implied by a record as ``F / a`` near its peak force:
ASSUMED, headforms weigh 3-7 kg and a drop carriage adds a few; a deceleration in g read
as m/s^2 (or the reverse) moves a 5 kg drop to 49 kg (or 0.51 kg), outside."""
STROKE_OVERRUN = 1.5
"""Most reconstructed stroke, as a multiple of the pad's ``--stroke``, that a record may
imply: a pad crushed past its stroke meets its end stop and cannot go on much further;
a deceleration too small (a unit slip) integrates to a head that never stops."""
RUNAWAY_FACTOR = 1e3
"""A fitted value this many times above or below its start ran to a bound of the log
parameterisation (0 or infinity): the drops do not hold it."""
ZERO_RELATIVE_ERROR = 1e-8
"""A standard error below this share of its value is 0 to round-off (the Gauss-Newton
pseudo-inverse's null direction), not a tight fit: no fit to measured drops is that tight."""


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
    parser.add_argument(
        "--accel-unit",
        choices=sorted(ACCEL_UNITS),
        default="m/s2",
        help="unit of the deceleration; a record whose implied dropped mass F/a (1-25 kg) or stroke (up to 1.5 "
        "--stroke) is implausible is refused, naming the unit that fits. A fitted value that ran to 0 or infinity, "
        "or whose standard error is 0 or undefined, is flagged (stderr, and 'flags' in the JSON)",
    )
    parser.add_argument("--adam-steps", type=_whole, default=200, help="Adam warm-up steps")
    parser.add_argument("--lbfgs-steps", type=_whole, default=200, help="L-BFGS steps")
    parser.add_argument(
        "--out",
        help="folder for fit.json (usable wherever a helmet name is: drop --pad, compare, evaluate --helmet) "
        "and fit.png",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def _records(args) -> list:
    import numpy as np

    from ..constants import STANDARD_GRAVITY_M_S2
    from ..io.drop_csv import read_drop_csv, reconstruct_drop, require_sample_interval

    speeds = args.speed * len(args.csv) if len(args.speed) == 1 else args.speed
    if len(speeds) != len(args.csv):
        fail(f"--speed takes one value or one per CSV ({len(args.csv)}), got {len(args.speed)}")
    accel_scale = ACCEL_UNITS[args.accel_unit] or STANDARD_GRAVITY_M_S2
    records = []
    for path, speed in zip(args.csv, speeds):
        time, accel, force = read_drop_csv(path, args.columns, _progress.say)
        time = np.asarray(time) * TIME_UNITS[args.time_unit]
        require_sample_interval(path, time)
        accel = np.asarray(accel) * accel_scale
        record = reconstruct_drop(time, accel, force, impact_speed_m_s=speed)
        _require_plausible_drop(path, args, accel, np.asarray(force), float(np.max(record.stroke_m)))
        records.append(record)
    return records


def implied_mass_kg(accel_m_s2, force_N) -> float:
    """The dropped mass [kg] a record implies, ``median(F / a)`` over the samples above
    half the peak force (where both signals stand well above their noise)."""
    import numpy as np

    loaded = (force_N > 0.5 * np.max(force_N)) & (accel_m_s2 > 0)
    return float(np.median(force_N[loaded] / accel_m_s2[loaded])) if np.any(loaded) else float("nan")


def _require_plausible_drop(path, args, accel_m_s2, force_N, stroke_m: float) -> None:
    """Exit 2 with one line if the record implies a dropped mass outside
    :data:`DROPPED_MASS_KG` or a stroke beyond :data:`STROKE_OVERRUN` times the pad's:
    a deceleration in the wrong unit, most likely (the line says which unit fits)."""
    import math

    from ..constants import STANDARD_GRAVITY_M_S2

    low, high = DROPPED_MASS_KG
    mass = implied_mass_kg(accel_m_s2, force_N)
    if low <= mass <= high and stroke_m <= STROKE_OVERRUN * args.stroke:
        return
    other = "m/s2" if args.accel_unit == "g" else "g"
    factor = STANDARD_GRAVITY_M_S2 if other == "m/s2" else 1 / STANDARD_GRAVITY_M_S2
    hint = (
        f"the deceleration looks like {other}: give --accel-unit {other}"
        if math.isfinite(mass) and low <= mass * factor <= high
        else "check the units of the deceleration and force columns and --stroke"
    )
    fail(
        f"{path}: with --accel-unit {args.accel_unit} the record implies a dropped mass F/a = {mass:.3g} kg "
        f"(plausible {low:g}-{high:g} kg) and a stroke of {1e3 * stroke_m:.3g} mm (the pad's is "
        f"{1e3 * args.stroke:g} mm, at most {STROKE_OVERRUN:g} times that); {hint}"
    )


def fit_flags(value: float, start: float, standard_error: float) -> list[str]:
    """What makes a fitted value suspect, in words (empty when nothing does): it ran to a
    bound of the log parameterisation (0 or infinity, :data:`RUNAWAY_FACTOR` from its
    start), or its standard error is 0 (to :data:`ZERO_RELATIVE_ERROR`) or undefined (the
    drops do not determine it)."""
    import math

    flags = []
    if not value / start <= RUNAWAY_FACTOR:
        flags.append(f"ran to the upper bound (infinity): {value:.3g}, started at {start:.3g}")
    elif not value / start >= 1 / RUNAWAY_FACTOR:
        flags.append(f"ran to the lower bound (0): {value:.3g}, started at {start:.3g}")
    if not (math.isfinite(standard_error) and standard_error > ZERO_RELATIVE_ERROR * abs(value)):
        shown = f"{standard_error:g}" if not math.isfinite(standard_error) or standard_error == 0 else "0 to round-off"
        flags.append(f"standard error is {shown}: these drops do not determine it")
    return flags


def run(args) -> int:
    import numpy as np

    from ..io.pad_fit_file import FIT_FORMAT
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
    fitted = {}
    for i, name in enumerate(names):
        value, first = float(fit.values[name]), float(getattr(start, name))
        error = float(uncertainty.standard_error[i])
        flags = fit_flags(value, first, error)
        for flag in flags:
            _progress.say(f"fit-pad: warning: {name} {flag}; fix it (leave it out of --parameters) or add drops")
        fitted[name] = {
            "value": value,
            "start": first,
            "standard_error": error,
            "relative_error": float(uncertainty.relative_error[i]),
            "flags": flags,
        }
    payload = {
        "format": FIT_FORMAT,
        "pad": args.pad,
        "csv": list(args.csv),
        "fitted": fitted,
        "suspect": any(entry["flags"] for entry in fitted.values()),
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

    import numpy as np

    from ..io.plots import plot_pad_fit
    from ..optimize.pad_fit import model_force_N

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    traces = []
    for record in records:
        model = model_force_N(pad, record)  # compiled once, not op by op
        traces.append(
            (np.asarray(record.time_s), np.asarray(record.stroke_m), np.asarray(record.force_N), np.asarray(model))
        )
    plot_pad_fit(folder / "fit.png", traces, payload["pad"])
    (folder / "fit.json").write_text(json.dumps(payload, indent=2) + "\n")
    return {"fit_file": str(folder / "fit.json"), "plot_file": str(folder / "fit.png")}


def _render(p: dict) -> str:
    lines = [f"fit-pad: {p['pad']} pad on {len(p['csv'])} drop(s), normalised loss {p['loss']:.4g}"]
    for name, f in p["fitted"].items():
        # A standard error JSON cannot hold (NaN, infinite) arrives as None.
        error = "n/a" if f["standard_error"] is None else f"{f['standard_error']:.2g}"
        relative = "n/a" if f["relative_error"] is None else f"{100 * f['relative_error']:.1f} %"
        lines.append(f"  {name:28s} {f['value']:.5g} +- {error} ({relative}), start {f['start']:.5g}")
        lines += [f"  SUSPECT: {name} {flag}" for flag in f["flags"]]
    for pair in p["nearly_unidentifiable"]:
        lines.append(f"  WARNING: {pair['a']} and {pair['b']} correlated r = {pair['r']:+.3f}")
    if "fit_file" in p:
        lines.append(f"  wrote {p['fit_file']} and {p['plot_file']}")
    return "\n".join(lines)
