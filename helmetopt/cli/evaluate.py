"""``helmetopt evaluate``: one helmet over the 24-test NFL linear-impactor matrix."""

import argparse

from ..constants import HELMETS
from . import _cache, _progress
from ._common import emit, fail, plot_folder
from ._matrix import (
    add_matrix_argument,
    add_model_argument,
    evaluate_helmet,
    expected_concussions,
    labels,
    plot_locations,
    resolved_model,
    strain_summary,
    warn_strain_extrapolation,
)

PLOT_FILE = "evaluate.png"
LINER_PLOT_FILES = ("liner.png", "liner_schedules.png")
"""What ``--plot`` writes besides :data:`PLOT_FILE` for a liner design: its dampers on
the head (by region, by stroke used) and each region's orifice schedule."""
ENGAGED_STROKE_M = 1e-4
"""A damper counts as stroked in the text report past this stroke [m] (numeric: 0.25 %
of a 40 mm stroke, far above the round-off of a damper the ram never loads)."""
MODEL_NOTES = {
    "planar": "planar reduced-order model of the NFL linear-impactor test; assumed geometry calibrated "
    "towards the paper's CM normalisers (docs/model.md section 5.2)",
    "3d": "3-D model of the NFL linear-impactor test (rigid head, shell, carriage; OC joint; liner of pad "
    "elements); ASSUMED values at their nominal, nothing tuned (docs/model.md section 16)",
}


def helmet_name(text: str) -> str:
    """argparse type: a built-in helmet or an existing file (a fit.json of fit-pad, read
    when used), or the error that lists them."""
    from pathlib import Path

    from .._validate import InputError, require_choice

    if text not in HELMETS and Path(text).is_file():
        return text
    try:
        require_choice("helmet", text, HELMETS)
    except InputError as error:
        raise argparse.ArgumentTypeError(f"{error}, or a fit.json of fit-pad") from None
    return text


ROW_METRICS = (
    "peak_linear_accel_g",
    "hic15",
    "peak_angular_accel_rad_s2",
    "peak_angular_velocity_rad_s",
    "bric",
    "damage",
    "mps95",
    "csdm15",
    "strain_max_abs_feature_z",
    "strain_out_of_distribution",
    "max_relative_displacement_m",
    "stroke_used_m",
    "bottomed_out",
)


def register(commands) -> None:
    parser = commands.add_parser("evaluate", help="score a helmet over the NFL linear-impactor test matrix")
    parser.add_argument(
        "--helmet",
        required=True,
        type=helmet_name,
        metavar="HELMET",
        help=f"helmet technology: {', '.join(HELMETS)}; or a fit.json of fit-pad (its fitted pad law over the "
        "matrix's engaged area and strokes)",
    )
    parser.add_argument(
        "--design",
        help="design.json of a fluid damper, or a liner design (helmetopt liner-design; the 3-D model); with "
        "--helmet liquid",
    )
    add_matrix_argument(parser)
    add_model_argument(parser, "the model a --design file was optimised on, else planar")
    parser.add_argument(
        "--location", action="append", help="print only these locations (repeatable); scores use every test"
    )
    parser.add_argument(
        "--plot",
        metavar="DIR",
        help=f"write {PLOT_FILE} (per-location bars against the --against helmets) here; for a liner design also "
        f"{' and '.join(LINER_PLOT_FILES)} (its dampers on the head by region and by stroke used, each region's "
        "orifice schedule against its closed form)",
    )
    parser.add_argument(
        "--against",
        nargs="+",
        type=helmet_name,
        metavar="HELMET",
        help="helmets drawn next to it with --plot (default: the conventional ones, foam, cone, air, beam, but itself)",
    )
    parser.add_argument(
        "--kinematics",
        metavar="DIR",
        help="write each test's head kinematics here as {location}_{speed}.csv (time_s, ax_g.. , wx_rad_s.., "
        "alphax_rad_s2..; SAE J211 head axes): exactly the record the brain-strain network was fed, readable by "
        "helmetopt metrics --csv and by an FE brain model",
    )
    parser.add_argument(
        "--no-helmets",
        action="store_true",
        help="with --design: leave the closed-form start and the conventional helmets out of the side-by-side "
        "table (each is one more simulation of the matrix; a machine's first run compiles each)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def design_report(design_file: str, metrics, matrix, command: str, helmets: bool = True, model: str = "planar") -> dict:
    """The other protocols of a design file's report: its drop certification (``certification``),
    the held-out set its optimisation scored (``held_out``, as recorded; None without one)
    and, with ``helmets``, its headline score beside its closed-form start's and the
    conventional helmets' on ``matrix`` by impactor model ``model`` (``side_by_side``:
    label -> score). A liner design's closed-form start is
    :func:`~helmetopt.io.liner_design.closed_form_start` (its dampers, regions and
    strokes, eq. 7 schedules), its certification each region's damper's
    (:func:`~helmetopt.cli._report.liner_certification`)."""
    from ..optimize.study import headline_score
    from . import _report
    from ._matrix import is_liner, read_any_design

    record = read_any_design(design_file)
    out = {
        "certification": _report.design_certification(design_file, command),
        "side_by_side": None,
        "held_out": _report.recorded_held_out(record.metadata),
    }
    if helmets:
        with _progress.phase(f"{command}: simulating the closed-form start on the {matrix.num_tests}-test matrix"):
            closed_metrics = closed_form_metrics(record, matrix, model)
        out["side_by_side"] = {
            "design": headline_score(vars(metrics)),
            "closed form": headline_score(vars(closed_metrics)),
            **_report.conventional_scores(matrix, model),
        }
        if is_liner(record):
            out["side_by_side_note"] = "closed form: the liner's dampers, regions and strokes with eq. 7 schedules"
    return out


def closed_form_metrics(record, matrix, model: str):
    """The per-test metrics (a namespace) of a design's closed-form start on ``matrix`` by
    impactor model ``model``: a liner design's :func:`~helmetopt.io.liner_design.closed_form_start`,
    a per-location design's :func:`~helmetopt.cli._report.closed_form_design` (on the 3-D
    model, on the liner as the design is); exits 3 if a test fails its result checks."""
    from ..io.liner_design import closed_form_start
    from . import _report
    from ._matrix import (
        _design_metrics,
        check_matrix3d_result,
        check_matrix_result,
        design_models3d,
        is_liner,
        liner_models3d,
        run_models3d,
    )

    label = "the closed-form start"
    if is_liner(record):
        closed = closed_form_start(record)
        metrics = run_models3d(liner_models3d(closed, matrix), matrix)
        check_matrix3d_result(matrix, metrics, label, closed.liner.regions)
        return metrics
    closed = _report.closed_form_design(record.metadata, matrix)
    if model == "3d":
        metrics = run_models3d(design_models3d(closed, matrix), matrix)
        check_matrix3d_result(matrix, metrics, label, closed)
        return metrics
    metrics = _design_metrics(closed, matrix)
    check_matrix_result(matrix, vars(metrics), label, closed)
    return metrics


def liner_dampers(liner, metrics, matrix) -> list[dict]:
    """Per damper of a liner design: its id, region, the largest stroke [m] it used over
    the tests, that over its stroke, and the test where it did (``evaluate``'s
    ``dampers``; the stroke view of ``liner.png``)."""
    import numpy as np

    # [tests, dampers]; a damper never pressed peaks at its start, 0 (less by round-off)
    strokes = np.maximum(np.asarray(metrics.element_stroke_m), 0.0)
    worst = np.argmax(strokes, axis=0)
    limit = np.asarray(liner.liner.region_stroke_m())[np.asarray(liner.liner.damper_region)]
    labels = matrix.test_labels()
    return [
        {
            "id": row["id"],
            "region": row["region"],
            "peak_stroke_m": float(strokes[worst[k], k]),
            "stroke_fraction": float(strokes[worst[k], k] / limit[k]),
            "worst_test": labels[int(worst[k])],
        }
        for k, row in enumerate(liner.dampers())
    ]


def run(args) -> int:
    import numpy as np

    from .._validate import require_choice
    from ..scenarios.helmets import HELMET_MASS_KG
    from ..scenarios.impactor3d_score import SOLVER_3D
    from ..scenarios.matrix import REPORTING_SOLVER, load_test_matrix
    from ._lock import check_output_folder

    matrix = load_test_matrix(args.matrix)
    names = matrix.location_names
    for name in args.location or []:
        require_choice("location", name, names)
    if args.design is not None and args.helmet != "liquid":
        fail(f"--design describes a fluid damper: use it with --helmet liquid, not {args.helmet!r}")
    if args.against is not None and args.plot is None:
        fail("--against names the helmets of the plot; give --plot DIR too")
    liner = None
    if args.design is not None:
        from ._matrix import is_liner, read_any_design

        read = read_any_design(args.design)
        liner = read if is_liner(read) else None
    folder = plot_folder(args.plot, (PLOT_FILE, *(LINER_PLOT_FILES if liner is not None else ())))
    kinematics_folder = None if args.kinematics is None else check_output_folder(args.kinematics, (), "--kinematics")
    args.model, model_source = resolved_model(args.model, args.design, "evaluate")
    matrix, metrics, score = evaluate_helmet(args.helmet, args.design, matrix, args.model)
    shown = set(args.location or matrix.location_names)
    rows = [
        {
            "location": matrix.location_names[int(loc)],
            "speed_m_s": float(speed),
            **{name: getattr(metrics, name)[i] for name in ROW_METRICS},
        }
        for i, (loc, speed) in enumerate(zip(np.asarray(matrix.location_index), np.asarray(matrix.speed_m_s)))
        if matrix.location_names[int(loc)] in shown
    ]
    payload = {
        "helmet": args.helmet,
        "design_file": args.design,
        "matrix_file": args.matrix,
        "num_tests": matrix.num_tests,
        "helmet_mass_kg": HELMET_MASS_KG.get(args.helmet) if args.design is None else None,
        "model": args.model,
        "model_source": model_source,
        "solver": (REPORTING_SOLVER if args.model == "planar" else SOLVER_3D).record(),
        "tests": rows,
        "combined_metric": score.combined_metric,
        **strain_summary(metrics),
        "expected_concussions": expected_concussions(score),
        "note": MODEL_NOTES[args.model],
        "plot_file": None,
        "kinematics_files": None,
    }
    if liner is not None:
        payload["dampers"] = liner_dampers(liner, metrics, matrix)
    warn_strain_extrapolation(payload, args.design or args.helmet)
    if args.design is not None:
        payload |= design_report(args.design, metrics, matrix, "evaluate", not args.no_helmets, args.model)
    if folder is not None:
        payload["plot_file"] = str(_plot(folder / PLOT_FILE, args, matrix, metrics))
        if liner is not None:
            payload["liner_plot_files"] = plot_liner_design(folder, liner, payload["dampers"])
    if kinematics_folder is not None:
        # The 3-D scoring's program and the built-in helmets' (fits too) return the records
        # they scored: the export is that record.
        scored = getattr(metrics, "kinematics", None)
        payload["kinematics_files"] = write_kinematics(
            kinematics_folder, args.helmet, args.design, matrix, args.model, scored
        )
    emit(payload, args.json, _render)
    return 0


def _kinematics_fields(matrix, pads, solver) -> dict:
    from ..scenarios.matrix import matrix_kinematics

    return _cache.fields(matrix_kinematics(matrix, pads, solver))


def write_kinematics(
    folder, helmet: str, design_file: str | None, matrix, model: str = "planar", scored: dict | None = None
) -> list[str]:
    """Each test's J211 head kinematics, the strain network's record, as one CSV per
    test in ``folder`` (by impactor model ``model``: the 3-D model's on all three axes;
    ``scored``: the records already scored, by name, else simulated again); returns
    the paths written."""
    import types

    from ..io.kinematics_csv import kinematics_file_name, write_kinematics_csv
    from ..scenarios.helmets import helmet_pads
    from ..scenarios.matrix import REPORTING_SOLVER
    from ._runs import read_checked_design as read_design

    if scored is not None:
        records = types.SimpleNamespace(**scored)
    elif model == "3d":
        from ._matrix import metrics3d

        with _progress.phase(f"evaluate: 3-D head kinematics of the {matrix.num_tests} tests"):
            # the scoring's program, run again (compiled already)
            records = types.SimpleNamespace(**metrics3d(helmet, design_file, matrix).kinematics)
    else:
        if design_file is None:
            pads = helmet_pads(helmet, matrix)
        else:
            pads = read_design(design_file).design_for(matrix.location_names).pads(matrix.location_index)
        with _progress.phase(f"evaluate: head kinematics of the {matrix.num_tests} tests"):
            records = _cache.cached_jit("matrix-kinematics", _kinematics_fields)(matrix, pads, REPORTING_SOLVER)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, (location, speed) in enumerate(zip(matrix.location_index.tolist(), matrix.speed_m_s.tolist())):
        path = folder / kinematics_file_name(matrix.location_names[location], speed)
        write_kinematics_csv(path, records, i)
        paths.append(str(path))
    return paths


def _plot(path, args, matrix, metrics):
    """Per-location bars of the helmet and the ``--against`` helmets (each evaluated as
    this command evaluates one); returns ``path``."""
    from ..scenarios.helmets import CONVENTIONAL_HELMETS

    against = args.against or [name for name in CONVENTIONAL_HELMETS if args.design is not None or name != args.helmet]
    names = labels([args.helmet if args.design is None else args.design, *against])
    results = {names[0]: metrics}
    for i, (name, helmet) in enumerate(zip(names[1:], against), start=1):
        _progress.say(f"evaluate: plot reference {i}/{len(against)} {helmet}")
        results[name] = evaluate_helmet(helmet, matrix=matrix, model=args.model)[1]
    return plot_locations(path, matrix, results)


def plot_liner_design(folder, liner, dampers: list[dict]) -> list[str]:
    """:data:`LINER_PLOT_FILES` of a liner design in ``folder``: its dampers on the head
    coloured by region and by the fraction of its stroke used (``dampers``:
    :func:`liner_dampers`), and each region's orifice schedule (solid) against its
    closed form (dashed, :func:`~helmetopt.io.liner_design.closed_form_start`). Returns
    the paths written."""
    import numpy as np

    from ..io.liner_design import closed_form_start
    from ..io.plots import plot_liner, plot_location_schedules

    folder.mkdir(parents=True, exist_ok=True)
    positions, regions = liner.liner.positions_m, liner.liner.damper_region
    fractions = [row["stroke_fraction"] for row in dampers]
    title = f"{liner.source}: {len(liner.damper_ids)} dampers in {len(liner.region_names)} region(s)"
    paths = [folder / name for name in LINER_PLOT_FILES]
    plot_liner(paths[0], positions, regions, list(liner.region_names), fractions, title)
    curves = {}
    for label, design in (("design", liner.liner.regions), ("closed form", closed_form_start(liner).liner.regions)):
        curves[label] = {}
        for r, name in enumerate(liner.region_names):
            stroke = np.linspace(0.0, float(design.max_stroke_m()[r]), 200)
            curves[label][name] = (stroke, np.asarray(design.location_area_m2(r, stroke)))
    title = "Orifice schedule per region (solid: the liner, dashed: its closed form, eq. 7)"
    plot_location_schedules(paths[1], curves["design"], curves["closed form"], title, "closed form")
    return [str(path) for path in paths]


def _render(p: dict) -> str:
    header = (
        f"{'loc':>4} {'v [m/s]':>7} {'a [g]':>7} {'HIC15':>7} {'alpha [rad/s2]':>14} "
        f"{'omega [rad/s]':>13} {'BrIC':>6} {'DAMAGE':>7} {'MPS95':>7} {'dTHIM [mm]':>10}"
    )
    title = f"evaluate: {p['helmet']} helmet" + (f" (design {p['design_file']})" if p["design_file"] else "")
    lines = [title + ("" if p["model"] == "planar" else f", {p['model']} model"), header]
    for r in p["tests"]:
        lines.append(
            f"{r['location']:>4} {r['speed_m_s']:7.1f} {r['peak_linear_accel_g']:7.1f} {r['hic15']:7.1f} "
            f"{r['peak_angular_accel_rad_s2']:14.0f} {r['peak_angular_velocity_rad_s']:13.2f} {r['bric']:6.3f} "
            f"{r['damage']:7.3f} {r['mps95']:7.4f} {r['max_relative_displacement_m'] * 1e3:10.3f}"
            + ("  BOTTOMED OUT" if r["bottomed_out"] else "")
            + ("  strain extrapolated" if r["strain_out_of_distribution"] else "")
        )
    lines.append(f"combined metric (paper eq. 8): {p['combined_metric']:.3f}")
    lines.append(
        f"brain strain (KTH-trained network): mean MPS95 {p['mean_mps95']:.4f}, mean CSDM15 {p['mean_csdm15']:.4f}"
        + (
            f"; {p['strain_out_of_distribution_tests']} test(s) outside its training spread"
            if p["strain_out_of_distribution_tests"]
            else ""
        )
    )
    lines.append(f"solver: {_solver_text(p['solver'])}")
    lines.append(f"expected concussions over the {p['num_tests']} tests:")
    for name, e in p["expected_concussions"].items():
        band = "no CI published" if e["ci95"] is None else f"95% CI {e['ci95'][0]:.3f} - {e['ci95'][1]:.3f}"
        lines.append(f"  {name:28s} {e['expected']:.3f}  ({band})")
    if p.get("dampers"):
        fullest = max(p["dampers"], key=lambda row: row["stroke_fraction"])
        used = sum(row["peak_stroke_m"] > ENGAGED_STROKE_M for row in p["dampers"])
        lines.append(
            f"liner: {used}/{len(p['dampers'])} dampers stroked over {ENGAGED_STROKE_M * 1e3:g} mm in the tests; "
            f"the most, {fullest['id']} "
            f"(region {fullest['region']}): {fullest['peak_stroke_m'] * 1e3:.2f} mm, "
            f"{100 * fullest['stroke_fraction']:.0f} % of its stroke, in {fullest['worst_test']}"
        )
    lines += render_design_report(p)
    return "\n".join(lines)


def render_design_report(p: dict) -> list[str]:
    """The side-by-side, certification and held-out tables of :func:`design_report`."""
    from . import _report

    lines = []
    if p.get("side_by_side"):
        lines.append(f"side by side on the {p['num_tests']} tests (reporting solver, {_solver_text(p['solver'])}):")
        lines += _report.score_rows(p["side_by_side"])
    if p.get("side_by_side_note"):
        lines.append(f"  ({p['side_by_side_note']})")
    if p.get("certification"):
        lines += _report.certification_rows({"design": p["certification"]})
        if p["certification"].get("dampers"):
            lines.append(f"  ({p['certification']['dampers']})")
    if p.get("held_out"):
        lines += [line[2:] for line in _report.held_out_rows(p["held_out"], "design")]
        lines.append(f"  ({p['held_out']['source']})")
    return lines


def _solver_text(record: dict) -> str:
    """``ExponentialDIRKSolver, 12.5 us steps`` or ``... (Tsit5, adaptive), rtol 1e-07``."""
    if record["step_s"] is None:
        return f"{record['name']}, rtol {record['rtol']:g}"
    return f"{record['name']}, {1e6 * record['step_s']:g} us steps"
