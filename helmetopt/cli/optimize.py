"""``helmetopt optimize``: gradient-based design of the fluid damper's orifice schedule
and stroke (config reference: :mod:`helmetopt.io.config`)."""

import dataclasses
import sys
from pathlib import Path

import equinox as eqx
import numpy as np

from ..io.config import load_config
from ..io.design import read_design
from ..io.plots import plot_force_stroke_designs, plot_history, plot_location_schedules, plot_metrics
from ..io.results import design_record, write_design, write_history, write_orifice_schedule
from ..models.head import THIM
from ..optimize.batches import DropBatch
from ..optimize.loop import optimize
from ..optimize.objectives import evaluate_design
from ..optimize.problem import build_problem
from ..scenarios.matrix import AP_SKULL_MASS_KG, LR_SKULL_MASS_KG
from ..scenarios.scoring import score_helmet
from ._common import EXIT_SOLVER_FAILURE, emit, fail, hold_out, positive_float

REPORTED_METRICS = (
    "peak_force_N",
    "hic15",
    "max_relative_displacement_m",
    "damage",
    "peak_angular_accel_rad_s2",
    "peak_angular_velocity_rad_s",
    "peak_linear_accel_g",
    "bric",
    "combined_metric",
    "concussion_risk",
    "stroke_used_m",
)
"""Per-test metrics of the summary (those the scenario computes)."""


def register(commands) -> None:
    parser = commands.add_parser("optimize", help="optimise a fluid-damper design (orifice schedule, stroke)")
    parser.add_argument("--config", type=Path, help="TOML configuration (default: built-in)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results/)")
    parser.add_argument("--head", choices=["rigid", "thim-ap", "thim-lr"], help="override [scenario] head")
    parser.add_argument(
        "--iterations",
        type=int,
        help="override [optimizer] adam_iterations; more than a checkpoint in --out has run extends it",
    )
    parser.add_argument(
        "--init", type=Path, metavar="DESIGN.json", help="start from a saved design (overrides [design] init)"
    )
    parser.add_argument("--stroke", type=positive_float("stroke", "m"), help="fix the stroke D [m] (both bounds)")
    parser.add_argument("--no-resume", action="store_true", help="ignore and overwrite an existing checkpoint")
    parser.add_argument("--json", action="store_true", help="print one JSON summary object")
    parser.set_defaults(run=run)


def _overridden(config, args):
    """The configuration with the command-line overrides applied."""
    if args.head:
        config = dataclasses.replace(config, scenario=dataclasses.replace(config.scenario, head=args.head))
    if args.iterations is not None:
        if args.iterations < 0:
            fail(f"--iterations must be >= 0, got {args.iterations}")
        config = dataclasses.replace(
            config, optimizer=dataclasses.replace(config.optimizer, adam_iterations=args.iterations)
        )
    if args.stroke:
        design = dataclasses.replace(
            config.design, min_stroke_m=args.stroke, max_stroke_m=args.stroke, initial_stroke_m=args.stroke
        )
        config = dataclasses.replace(config, design=design)
    if args.init is not None:
        config = dataclasses.replace(config, design=dataclasses.replace(config.design, init=str(args.init)))
    return config


def _metrics_table(metrics: dict) -> dict:
    return {name: np.asarray(metrics[name]).tolist() for name in REPORTED_METRICS if name in metrics}


def _score(metrics: dict) -> dict | None:
    """The matrix's headline numbers, as ``helmetopt evaluate`` computes them: Combined
    Metric, means over the tests, expected concussions per risk function (None on a
    drop scenario)."""
    if "peak_angular_velocity_rad_s" not in metrics:
        return None
    score = score_helmet(metrics)
    means = {
        f"mean_{name}": float(np.mean(metrics[name]))
        for name in ("damage", "peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15")
    }
    return {
        "combined_metric": float(score.combined_metric),
        **means,
        "expected_concussions": {name: float(e.expected) for name, e in score.expected_concussions.items()},
    }


def run(args) -> int:
    config = _overridden(load_config(args.config), args)
    start = read_design(config.design.init).starting_design if config.design.init else None
    out = hold_out(args.out, ("design.json", "history.csv", "orifice_schedule.csv", "checkpoint.npz"))
    problem = build_problem(config, start)
    checkpoint = out / "checkpoint.npz" if config.output.checkpoint else None
    if checkpoint is not None and args.no_resume and checkpoint.exists():
        checkpoint.unlink()
    progress = (lambda line: sys.stderr.write(line + "\n")) if not args.json else (lambda line: None)
    try:
        result = optimize(
            problem.design,
            problem.spec,
            problem.objective,
            problem.batch,
            config.optimizer,
            checkpoint,
            config.fingerprint(),
            progress,
        )
    except FloatingPointError as error:
        fail(str(error), EXIT_SOLVER_FAILURE)
    # The objective is what the optimiser minimised (its solver); the metrics and scores
    # are simulated as helmetopt evaluate simulates them (the reporting solver), so that
    # both commands give one number per quantity.
    trained_before = evaluate_design(problem.design, problem.batch)
    trained_after = evaluate_design(result.design, problem.batch)
    report = problem.batch.for_reporting()
    before, after = (
        (trained_before, trained_after)
        if report is problem.batch
        else (evaluate_design(problem.design, report), evaluate_design(result.design, report))
    )
    if not bool(np.all(after["solver_succeeded"])):
        fail("the ODE solver failed on the optimised design; no design was written", EXIT_SOLVER_FAILURE)
    objective = problem.objective
    summary = {
        "objective_initial": float(objective.value(trained_before, problem.design, problem.batch)),
        "objective_final": float(objective.value(trained_after, result.design, problem.batch)),
        "objective_terms": list(objective.names),
        "objective_terms_initial": np.asarray(
            objective.aggregated(trained_before, problem.design, problem.batch)
        ).tolist(),
        "objective_terms_final": np.asarray(objective.aggregated(trained_after, result.design, problem.batch)).tolist(),
        "objective_solver": problem.batch.solver_record(),
        "iterations": result.iterations,
        "stop_reason": result.stop_reason,
        "solver": report.solver_record(),
        "tests": {
            "speed_m_s": np.asarray(problem.batch.speed_m_s).tolist(),
            "location": [problem.batch.location_names[i] for i in np.asarray(problem.batch.location_index)],
        },
        "metrics_initial": _metrics_table(before),
        "metrics_final": _metrics_table(after),
    }
    if (score_initial := _score(before)) is not None:
        summary |= {"score_initial": score_initial, "score_final": _score(after)}
    design_file = out / "design.json"
    write_design(design_file, design_record(result.design, problem.batch.location_names), summary, config.as_dict())
    write_history(out / "history.csv", result.history)
    write_orifice_schedule(out / "orifice_schedule.csv", result.design, problem.batch.location_names)
    if config.output.plots:
        _plots(out, problem, result, summary, config)
    emit({**summary, "design_file": str(design_file), "output_dir": str(out)}, args.json, _render)
    return 0


def _plots(out: Path, problem, result, summary: dict, config) -> None:
    batch = problem.batch
    designs = {"start": problem.design, "optimised": result.design}
    schedules = {}
    for label, design in designs.items():
        schedules[label] = {}
        for i, name in enumerate(batch.location_names):
            stroke = np.linspace(0.0, float(design.max_stroke_m()[i]), 200)
            schedules[label][name] = (stroke, np.asarray(design.location_area_m2(i, stroke)))
    plot_location_schedules(out / "orifice_schedule.png", schedules["optimised"], schedules["start"])
    drop, head = force_stroke_drop(batch, config.scenario)
    trajectories = eqx.filter_jit(drop.trajectories)
    traces = {}
    for label, design in designs.items():
        run = trajectories(design.pads(np.zeros(drop.num_tests, dtype=int)))
        traces[label] = {}
        for t, speed in enumerate(np.asarray(drop.speed_m_s)):
            impact = np.asarray(run.time_s[t]) <= float(run.impact_duration_s[t])
            traces[label][f"{speed:g} m/s"] = (np.asarray(run.stroke_m[t])[impact], np.asarray(run.force_N[t])[impact])
    where = "the damper" if isinstance(batch, DropBatch) else f"location {batch.location_names[0]}'s damper"
    title = f"Force vs stroke, {head}\ndropped onto {where} (solid: optimised, dashed: start)"
    plot_force_stroke_designs(out / "force_stroke.png", traces["optimised"], traces["start"], title)
    plot_history(out / "objective_history.png", result.history)
    labels = [f"{loc} {v:g}" for loc, v in zip(summary["tests"]["location"], summary["tests"]["speed_m_s"])]
    plot_metrics(out / "metrics.png", labels, summary["metrics_initial"], summary["metrics_final"])


def force_stroke_drop(batch, scenario) -> tuple[DropBatch, str]:
    """The drop behind force_stroke.png and the head it uses, in words: the drop
    scenario itself, or for the matrix the THIM A-P head (0.45 + 4.09 = 4.54 kg, the
    mass the matrix's designs are sized for) at the matrix's speeds. The matrix's own
    impacts are not a head on a wall: their force-stroke curve mixes in the rig."""
    drop = (
        batch
        if isinstance(batch, DropBatch)
        else DropBatch(THIM.anterior_posterior(), np.unique(np.asarray(batch.speed_m_s)))
    )
    head = drop.head
    sizing = "" if isinstance(batch, DropBatch) else f", the {scenario.kind} design's sizing head"
    if isinstance(head, THIM):
        skull = float(head.skull_mass_kg)
        side = {AP_SKULL_MASS_KG: "A-P ", LR_SKULL_MASS_KG: "L-R "}.get(skull, "")
        return drop, (
            f"THIM {side}head ({skull:g} + {float(head.brain_mass_kg):g} = {float(head.total_mass_kg):.3g} kg{sizing})"
        )
    return drop, f"rigid head ({float(head.total_mass_kg):.3g} kg{sizing})"


def _render(p: dict) -> str:
    return "\n".join(
        [
            f"optimize: {p['iterations']} iterations ({p['stop_reason']})",
            f"  objective  {p['objective_initial']:.6g} -> {p['objective_final']:.6g}",
            *(
                f"  {name:22s} {a:.6g} -> {b:.6g}"
                for name, a, b in zip(p["objective_terms"], p["objective_terms_initial"], p["objective_terms_final"])
            ),
            *(
                [
                    f"  combined metric {p['score_initial']['combined_metric']:.4f} "
                    f"-> {p['score_final']['combined_metric']:.4f}, "
                    f"mean DAMAGE {p['score_initial']['mean_damage']:.4f} -> {p['score_final']['mean_damage']:.4f}"
                ]
                if "score_final" in p
                else []
            ),
            f"  metrics by {p['solver']['name']}"
            + (f", {1e6 * p['solver']['step_s']:g} us steps" if p["solver"]["step_s"] else ""),
            f"  design     {p['design_file']}",
        ]
    )
