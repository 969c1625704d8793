"""``helmetopt pareto``: a Pareto front of one objective term against the stroke or a
ceiling (:mod:`helmetopt.optimize.pareto`), written as JSON, CSV, PNG and one design
file per point: a per-location design, or with ``--liner`` (``[design] liner = true``,
``--init LINER.json``) a liner design (``helmetopt-design/2``) written as ``optimize``
writes its own."""

import csv
import json
from pathlib import Path

import numpy as np

from .._atomic import atomic_open, write_text_atomic
from ..io.config import load_config
from ..io.jsonable import to_jsonable
from ..io.plots import plot_pareto
from ..io.results import write_design
from ..optimize.pareto import PARETO_X, PARETO_Y, X_UNITS, exact_metric, pareto_front, point_settings
from ..optimize.study import SolverFailure
from . import _progress
from ._common import EXIT_SOLVER_FAILURE, emit, fail, hold_out, positive_float
from ._matrix import add_model_argument, is_liner
from ._runs import read_checked_any_design
from ._studies import overridden, study_record, study_start

X_DISPLAY = {
    "stroke": ("stroke D [mm]", 1e3),
    "hic15": ("HIC15 ceiling on every impact", 1.0),
    "peak_force": ("peak force ceiling [kN]", 1e-3),
}
"""Axis label and the factor from SI to the plotted unit, per x."""

PLAUSIBLE_STROKE_M = (0.005, 0.2)
"""A helmet damper's stroke lies within 5-200 mm: outside, the value is a unit slip."""


def register(commands) -> None:
    parser = commands.add_parser("pareto", help="Pareto front of an objective term against stroke or a ceiling")
    parser.add_argument("--config", type=Path, help="TOML configuration (default: built-in)")
    parser.add_argument("--x", choices=PARETO_X, default="stroke", help="held fixed (stroke) or bounded (ceilings)")
    parser.add_argument("--y", choices=PARETO_Y, default="expected_concussions", help="objective term to minimise")
    parser.add_argument("--points", type=int, default=5, help="number of points (>= 2, default 5)")
    parser.add_argument(
        "--from", dest="start", type=positive_float("--from", "[m or N or -]"), help="loosest x (stroke: largest)"
    )
    parser.add_argument("--to", dest="stop", type=positive_float("--to", "[m or N or -]"), help="tightest x")
    parser.add_argument("--iterations", type=int, help="Adam iterations per point (default: [optimizer])")
    parser.add_argument(
        "--init",
        type=Path,
        metavar="DESIGN.json",
        help="start the first point from a design; a liner design (helmetopt-design/2) makes the front a liner's "
        "(--liner)",
    )
    parser.add_argument(
        "--liner",
        action="store_true",
        help="a front of one helmet, a liner of dampers at positions on the head, on the 3-D model (sets [design] "
        "liner = true; each point written as a liner design; start: as optimize --liner; docs/liner.md)",
    )
    parser.add_argument(
        "--matrix", metavar="FILE.toml", help="the test matrix (overrides [scenario] matrix); matrix scenario only"
    )
    add_model_argument(parser, "[scenario] model, else planar (a liner: 3d)")
    parser.add_argument("--out", type=Path, default=Path("results/pareto"), help="output directory")
    parser.add_argument("--json", action="store_true", help="print one JSON summary object")
    parser.set_defaults(run=run)


def _values(args, config) -> list[float]:
    """The x values, loosest first (each point warm-starts the next, tighter one)."""
    if args.points < 2:
        fail(f"--points must be >= 2, got {args.points}")
    start, stop = args.start, args.stop
    if args.x == "stroke" and start is None and stop is None:
        start, stop = config.design.max_stroke_m, config.design.min_stroke_m
    if start is None or stop is None:
        fail(f"--x {args.x} needs --from and --to (the loosest and the tightest ceiling)")
    low, high = PLAUSIBLE_STROKE_M
    if args.x == "stroke" and not low <= min(start, stop) <= max(start, stop) <= high:
        fail(f"stroke --from {start} --to {stop} must be in metres ({1e3 * low:g}-{1e3 * high:g} mm), e.g. 0.045 0.030")
    if start == stop:
        fail(f"--from and --to are both {start}: a front needs two different values")
    return np.linspace(start, stop, args.points).tolist()


def run(args) -> int:
    if args.iterations is not None and args.iterations < 1:
        fail(f"--iterations must be >= 1, got {args.iterations}")
    init = read_checked_any_design(args.init) if args.init is not None else None
    config = overridden(load_config(args.config, args.liner or is_liner(init)), args)
    values = _values(args, config)
    point_settings(config, args.x, values[0], args.y)  # a front that cannot move is refused before it runs
    start, liner_file, region_names = study_start(config, init)
    names = [f"design_point_{i}.json" for i in range(len(values))]
    out = hold_out(args.out, ("pareto.json", "pareto.csv", "pareto.png", *names))
    progress = _progress.say
    try:
        points, studies = pareto_front(config, args.x, args.y, values, progress, start, region_names)
    except (FloatingPointError, SolverFailure) as error:
        fail(str(error), EXIT_SOLVER_FAILURE)
    for name, point, study, value in zip(names, points, studies, values):
        path = out / name
        record = study_record(study.result.design, study.problem.design_names, liner_file)
        # The point's own settings: its stroke bounds are the file's (a reader refuses two pairs)
        write_design(path, record, study.summary, point_settings(config, args.x, value, args.y).as_dict())
        point["design_file"] = str(path)
    x_label, x_scale = X_DISPLAY[args.x]
    y_label = f"mean {exact_metric(args.y)} per impact"
    plot_pareto(out / "pareto.png", points, x_label, y_label, x_scale)
    _write_csv(out / "pareto.csv", points)
    summary = {
        "x": args.x,
        "x_unit": X_UNITS[args.x],
        "y": args.y,
        "y_metric": exact_metric(args.y),
        "solver": studies[0].summary["solver"],
        "points": points,
        "plot": str(out / "pareto.png"),
        "table": str(out / "pareto.csv"),
    }
    write_text_atomic(out / "pareto.json", json.dumps(to_jsonable(summary), indent=2) + "\n")
    emit(summary, args.json, _render)
    return 0


def _write_csv(path: Path, points: list[dict]) -> None:
    """One row per point: x, y_mean, feasibility, dominance, and the headline scores."""
    scored = [p for p in points if "score" in p]
    risks = sorted(scored[0]["score"]["expected_concussions"]) if scored else []
    header = ["x", "y_mean", "feasible", "non_dominated", "combined_metric", "mean_damage"]
    with atomic_open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*header, *(f"expected_concussions_{name}" for name in risks)])
        for p in points:
            score = p.get("score", {})
            writer.writerow(
                [p["x"], p["y_mean"], p["feasible"], p["non_dominated"]]
                + [score.get("combined_metric", ""), score.get("mean_damage", "")]
                + [score["expected_concussions"][name] for name in risks]
            )


def _render(s: dict) -> str:
    label, scale = X_DISPLAY[s["x"]]
    lines = [f"pareto: {s['y']} against {s['x']}, {len(s['points'])} points", f"  {label:>30}  mean {s['y_metric']}"]
    for p in s["points"]:
        flag = "" if p["feasible"] else "  infeasible"
        flag += "" if p["non_dominated"] or not p["feasible"] else "  dominated"
        lines.append(f"  {scale * p['x']:30.4g}  {p['y_mean']:.6g}{flag}")
    lines.append(f"  plot {s['plot']}; table {s['table']}")
    return "\n".join(lines)
