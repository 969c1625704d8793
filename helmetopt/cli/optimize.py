"""``helmetopt optimize``: gradient-based design of the fluid damper's orifice schedule
and stroke (config reference: :mod:`helmetopt.io.config`)."""

from pathlib import Path

import equinox as eqx
import numpy as np

from .._errors import OptimizationInterrupted
from ..io.config import load_config
from ..io.results import write_design, write_history, write_orifice_schedule
from ..models.head import HEADS
from ..optimize.batches import DropBatch, force_stroke_drop
from ..optimize.study import SolverFailure, run_study
from . import _progress, _report
from ._common import EXIT_INFEASIBLE, EXIT_SOLVER_FAILURE, emit, fail, hold_out, on_interrupt, positive_float
from ._matrix import add_model_argument, warn_strain_extrapolation
from ._report import TERM_LABELS, objective_term_label  # noqa: F401  (TERM_LABELS: the names, public here)
from ._runs import read_checked_any_design
from ._studies import overridden, study_record, study_start


def register(commands) -> None:
    parser = commands.add_parser("optimize", help="optimise a fluid-damper design (orifice schedule, stroke)")
    parser.add_argument("--config", type=Path, help="TOML configuration (default: built-in)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results/)")
    parser.add_argument("--head", choices=list(HEADS), help="override [scenario] head (drop scenario)")
    parser.add_argument(
        "--matrix",
        metavar="FILE.toml",
        help="train and report on this test matrix (own speeds, locations or geometry, in the layout of "
        "helmetopt/data/nfl_test_matrix.toml; overrides [scenario] matrix, which is read from the config "
        "file's folder); matrix scenario only. A [scenario] key the chosen kind does not read (such as "
        "speeds_m_s with the matrix) is refused, not ignored",
    )
    add_model_argument(parser, "[scenario] model, else planar; recorded in the design file for evaluate --design")
    parser.add_argument(
        "--iterations",
        type=int,
        help="override [optimizer] adam_iterations; more than a checkpoint in --out has run extends it",
    )
    parser.add_argument(
        "--init",
        type=Path,
        metavar="DESIGN.json",
        help="start from a saved design (overrides [design] init); a liner design (helmetopt-design/2) makes the "
        "run a liner's (--liner)",
    )
    parser.add_argument(
        "--liner",
        action="store_true",
        help="optimise one helmet, a liner of dampers at positions on the head, over every test of the 3-D model "
        "(sets [design] liner = true; start: the default liner, or --init's, a per-location design mapped onto it; "
        "docs/liner.md)",
    )
    parser.add_argument(
        "--stroke", type=positive_float("stroke", "m", "stroke_m"), help="fix the stroke D [m] (both bounds)"
    )
    parser.add_argument("--no-resume", action="store_true", help="ignore and overwrite an existing checkpoint")
    parser.add_argument("--json", action="store_true", help="print one JSON summary object")
    parser.set_defaults(run=run)


def run(args) -> int:
    from ..io.liner_design import LinerDesignFile

    init = read_checked_any_design(args.init) if args.init is not None else None
    config = overridden(load_config(args.config, args.liner or isinstance(init, LinerDesignFile)), args)
    start, liner_file, region_names = study_start(config, init)
    outputs = ("design.json", "design_infeasible.json", "closed_form.json", "history.csv", "orifice_schedule.csv")
    plots = ("orifice_schedule.png", "force_stroke.png", "objective_history.png", "metrics.png")
    out = hold_out(args.out, (*outputs, *plots, "checkpoint.npz"), kept=("checkpoint.npz",))
    checkpoint = out / "checkpoint.npz" if config.output.checkpoint else None
    if checkpoint is not None and args.no_resume and checkpoint.exists():
        checkpoint.unlink()
    progress = _progress.say
    try:
        study = run_study(config, start, checkpoint, progress, region_names)
    except (FloatingPointError, SolverFailure) as error:
        fail(str(error), EXIT_SOLVER_FAILURE)
    problem, result, summary = study.problem, study.result, study.summary
    names = problem.design_names
    design_file = out / ("design.json" if study.feasible else "design_infeasible.json")
    on_interrupt(OptimizationInterrupted(result.iterations, checkpoint, "writing", out))
    write_design(design_file, study_record(result.design, names, liner_file), summary, config.as_dict())
    on_interrupt(OptimizationInterrupted(result.iterations, checkpoint, "written", design_file))
    write_design(out / "closed_form.json", study_record(problem.closed_form, names, liner_file), {}, config.as_dict())
    write_history(out / "history.csv", result.history)
    if study.feasible:
        write_orifice_schedule(out / "orifice_schedule.csv", result.design, names)
    if config.output.plots:
        progress("plotting")
        _plots(out, problem, result, summary, config)
    matrix_file = (config.scenario.matrix or None) if config.scenario.kind == "matrix" else None
    o = config.objective
    labels = [objective_term_label(name, o.aggregate, o.risk_function) for name in summary["objective_terms"]]
    payload = {
        **summary,
        "objective_aggregate": config.objective.aggregate,
        "objective_term_labels": labels,
        "objective_change_percent": _change_percent(summary["objective_final"], summary["objective_initial"]),
        "matrix_file": matrix_file,
        "design_file": str(design_file),
        "output_dir": str(out),
    }
    if payload.get("score_final"):  # the matrix: its NFL tests come first in the metrics
        nfl = payload["training_set"]["nfl_tests"]
        strain = {
            "strain_out_of_distribution_tests": payload["score_final"]["strain_out_of_distribution_tests"],
            "strain_max_abs_feature_z": max(payload["metrics_final"]["strain_max_abs_feature_z"][:nfl]),
            "num_tests": nfl,
        }
        warn_strain_extrapolation(strain, "the optimised design")
    if config.scenario.kind == "matrix":
        payload |= _protocols(problem, result, config, matrix_file)
    emit(payload, args.json, _render)
    if not study.feasible:
        worst = summary["worst_violation"]
        fail(
            f"no feasible design found: {worst['name']} is {_constraint_value(worst)} against the limit "
            f"{_constraint_limit(worst)}; the least infeasible design is in {design_file}. Relax the limit, "
            "widen [design] min_stroke_m/max_stroke_m, or run more --iterations",
            EXIT_INFEASIBLE,
        )
    return 0


def _change_percent(final: float, initial: float) -> float | None:
    return None if initial == 0 else 100.0 * (final - initial) / abs(initial)


def _protocols(problem, result, config, matrix_file) -> dict:
    """The other protocols' report: the optimised and closed-form designs' drop
    certification (the run's protocol, or the standard one where the run has none) and,
    with ``[output] compare_helmets``, the conventional helmets on the same matrix."""
    from ..scenarios.certification import DropCertification
    from ..scenarios.matrix import load_test_matrix

    certification = config.certification()
    source = "the run's constraint ([constraints] certification_* or a drop_certification scenario's limits)"
    if certification is None:
        certification, source = DropCertification.standard(), f"{_report.STANDARD_PROTOCOL}, not a constraint here"
    names = problem.design_names
    drops = certification.num_drops(len(names))
    _progress.say(f"drop certification of the optimised and closed-form designs ({drops} drops each)")
    out = {
        "certification": {
            label: _report.certification_report(certification, problem.drop_dampers(design), names, source)
            for label, design in (("final", result.design), ("closed_form", problem.closed_form))
        },
        "conventional_helmets": None,
    }
    if config.output.compare_helmets:
        out["conventional_helmets"] = _report.conventional_scores(load_test_matrix(matrix_file), config.scenario.model)
    return out


def _constraint_value(row: dict) -> str:
    if row["kind"] == "bounds":
        return str(row["value"])
    where = f" (worst: {row['worst_row']})" if "worst_row" in row else ""
    return f"{row['value']:.6g} {row['unit']}".strip() + where


def _constraint_limit(row: dict) -> str:
    if row["kind"] == "bounds":
        return str(row["limit"])
    return f"{'<=' if row['kind'] == 'max' else '>='} {row['limit']:.6g} {row['unit']}".strip()


def _plots(out: Path, problem, result, summary: dict, config) -> None:
    # Imported here, after the run: matplotlib would add its import time to the wait
    # before iteration 0.
    from ..io.plots import plot_force_stroke_designs, plot_history, plot_location_schedules, plot_metrics

    batch = problem.batch
    designs = {"start": problem.design, "optimised": result.design}
    schedules = {}
    for label, design in designs.items():
        schedules[label] = {}
        for i, name in enumerate(problem.design_names):
            stroke = np.linspace(0.0, float(design.max_stroke_m()[i]), 200)
            schedules[label][name] = (stroke, np.asarray(design.location_area_m2(i, stroke)))
    plot_location_schedules(out / "orifice_schedule.png", schedules["optimised"], schedules["start"])
    drop, head = force_stroke_drop(batch, config.scenario)
    trajectories = eqx.filter_jit(drop.trajectories)
    traces = {}
    for label, design in designs.items():
        run = trajectories(problem.drop_dampers(design).pads(np.zeros(drop.num_tests, dtype=int)))
        traces[label] = {}
        for t, speed in enumerate(np.asarray(drop.speed_m_s)):
            impact = np.asarray(run.time_s[t]) <= float(run.impact_duration_s[t])
            traces[label][f"{speed:g} m/s"] = (np.asarray(run.stroke_m[t])[impact], np.asarray(run.force_N[t])[impact])
    where = "the damper" if isinstance(batch, DropBatch) else f"location {problem.design_names[0]}'s damper"
    if problem.names:
        where = f"region {problem.design_names[0]}'s damper carrying its share of the head"
    title = f"Force vs stroke, {head}\ndropped onto {where} (solid: optimised, dashed: start)"
    plot_force_stroke_designs(out / "force_stroke.png", traces["optimised"], traces["start"], title)
    plot_history(out / "objective_history.png", result.history)
    labels = [f"{loc} {v:g}" for loc, v in zip(summary["tests"]["location"], summary["tests"]["speed_m_s"])]
    plot_metrics(out / "metrics.png", labels, summary["metrics_initial"], summary["metrics_final"])


def _solver_words(record: dict) -> str:
    return record["name"] + (f", {1e6 * record['step_s']:g} us steps" if record["step_s"] else "")


def _render(p: dict) -> str:
    return "\n".join(
        [
            f"optimize: {p['iterations']} iterations ({p['stop_reason']})",
            f"  objective  {p['objective_initial']:.6g} -> {p['objective_final']:.6g}  ({_change_text(p)}sum of the "
            "weighted terms, each scaled by its start value)",
            f"  objective terms: smooth surrogates (smooth peaks) over the {len(p['tests']['speed_m_s'])} "
            f"training impacts{_named_terms_text(p)}, by the training solver ({_solver_words(p['objective_solver'])}):",
            *(
                f"    {label:32s} {a:.6g} -> {b:.6g}"
                for label, a, b in zip(
                    p["objective_term_labels"], p["objective_terms_initial"], p["objective_terms_final"]
                )
            ),
            *_render_scores(p),
            *_render_constraints(p["constraints"]),
            *_render_certification(p),
            *_render_validation(p),
            f"  metrics (exact, not smoothed) by the reporting solver, {_solver_words(p['solver'])}",
            f"  design     {p['design_file']}",
        ]
    )


def _named_terms_text(p: dict) -> str:
    """Where the objective has terms on named scenarios, that they average their own rows."""
    named = sorted({name.partition(".")[0] for name in p.get("objective_terms", []) if "." in name})
    return f" (those of {', '.join(named)}: over its own rows)" if named else ""


def _change_text(p: dict) -> str:
    change = p.get("objective_change_percent")
    if change is None:
        return ""
    size = f"{change:+.1f}" if abs(change) >= 0.95 or change == 0 else f"{change:+.2g}"  # never "-0.0 %"
    return f"{size} % from the start; "


def _render_scores(p: dict) -> list[str]:
    if "score_final" not in p:
        return []
    tests = p["training_set"]["nfl_tests"]
    where = "NFL tests" if p.get("matrix_file") is None else f"tests of {p['matrix_file']}"
    lines = [f"  the {tests} {where} (exact metrics, by the reporting solver, {_solver_words(p['solver'])}):"]
    columns = {"optimised": p["score_final"], "closed form": p["score_closed_form"]}
    lines += _report.score_rows(columns | (p.get("conventional_helmets") or {}))
    if "score_training_set" in p:
        lines.append(f"  training set (the tests and {p['training_set']['random_impacts']} random impacts):")
        training = p["score_training_set"]
        lines += _report.score_rows({"optimised": training["final"], "closed form": training["closed_form"]})
    return lines


def _render_constraints(rows: list[dict]) -> list[str]:
    lines = ["  constraints:"]
    for row in rows:
        state = ("active" if row["active"] else "inactive") + ("" if row["feasible"] else ", VIOLATED")
        multiplier = f", multiplier {row['max_multiplier']:.3g}" if "max_multiplier" in row else ""
        if row["kind"] == "bounds":
            low, high = row["limit"]
            strokes = ", ".join(f"{1e3 * v:.2f}" for v in row["value"])
            lines.append(f"    stroke in [{1e3 * low:g}, {1e3 * high:g}] mm: {strokes} mm ({state})")
        else:
            lines.append(
                f"    {row['name']:<17} {_constraint_value(row)} {_constraint_limit(row)} ({state}{multiplier})"
            )
        if "drops" in row:
            failed = [drop["drop"] for drop in row["drops"] if not drop["passed"]]
            verdict = "every drop passes" if not failed else f"FAILS on {len(failed)}: {', '.join(failed)}"
            lines.append(f"      {len(row['drops'])} drops (heads x locations x speeds): {verdict}")
    return lines


def _render_certification(p: dict) -> list[str]:
    if "certification" not in p:
        return []
    reports = p["certification"]
    return _report.certification_rows({"optimised": reports["final"], "closed form": reports["closed_form"]})


def _render_validation(p: dict) -> list[str]:
    if "validation" not in p:
        return []
    return _report.held_out_rows(p["validation"], "optimised")
