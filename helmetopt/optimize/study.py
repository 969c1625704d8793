"""A design study from start to finish: build the problem, optimise, then score the
starting, optimised and closed-form designs as ``helmetopt evaluate`` and ``helmetopt
sweep`` score them (the CLI only reads the settings from a config file and writes the files).

The reported figures come from the reporting solver, so they equal ``helmetopt evaluate
--design`` on the written file; the objective is the optimiser's own (its solver is
named beside it). Matrix studies report the 24 NFL tests' scores, the training set's
figures when ``[robust] samples`` adds random impacts, and a held-out Monte Carlo set
drawn with ``[robust] validation_seed``, reproducible with ``helmetopt sweep --design
design.json --samples M --seed S --chunk C`` (the summary gives M, S and C).
"""

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..scenarios.impactor3d_liner import liner_impactor3d, liner_shear
from ..scenarios.result_checks import problems_text, result_problems
from ..scenarios.sampling3d import Impact3DDistribution
from ..scenarios.scoring import score_helmet
from ..scenarios.sweep import SWEEP_SOLVER, run_sweep, sweep_metrics_for
from ..scenarios.sweep3d import run_sweep3d, sweep_metrics3d_for
from .batches import MatrixBatch
from .checkpoint import OptimizationInterrupted
from .constraints import CEILING_METRICS, worst_violation
from .liner_design import Design, LinerDesign
from .loop import OptimizationResult, design_metrics, optimize
from .objectives import evaluate_design
from .problem import DesignProblem, build_problem
from .scenario_set import split_name
from .settings import RobustSettings, StudySettings

REPORTED_METRICS = (
    "peak_force_N",
    "hic15",
    "max_relative_displacement_m",
    "damage",
    "peak_angular_accel_rad_s2",
    "peak_angular_velocity_rad_s",
    "peak_linear_accel_g",
    "bric",
    "mps95",
    "csdm15",
    "strain_out_of_distribution",
    "strain_max_abs_feature_z",
    "combined_metric",
    "concussion_risk",
    "stroke_used_m",
)
"""Per-test metrics of the summary (those the scenario computes)."""

HEADLINE_MEANS = ("damage", "mps95", "csdm15", "peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15")
"""Metrics whose mean over the tests the score reports (as ``mean_<name>``)."""


class SolverFailure(RuntimeError):
    """The ODE solver failed on a design the study reports."""


@dataclasses.dataclass(frozen=True)
class DesignStudy:
    """The problem, the optimiser's result, and the summary (a JSON-ready dict)."""

    problem: DesignProblem
    result: OptimizationResult
    summary: dict

    @property
    def feasible(self) -> bool:
        return self.summary["constraints_feasible"]


def metrics_table(metrics: dict) -> dict:
    """The summary's per-test lists of :data:`REPORTED_METRICS`."""
    return {name: np.asarray(metrics[name]).tolist() for name in REPORTED_METRICS if name in metrics}


def headline_score(metrics: dict) -> dict | None:
    """The matrix's headline numbers as ``helmetopt evaluate`` computes them: Combined
    Metric, means over the tests and expected concussions per risk function (None for
    a drop)."""
    if "peak_angular_velocity_rad_s" not in metrics:
        return None
    score = score_helmet(metrics)
    return {
        "combined_metric": float(score.combined_metric),
        **{f"mean_{name}": float(np.mean(metrics[name])) for name in HEADLINE_MEANS},
        "strain_out_of_distribution_tests": int(np.sum(metrics["strain_out_of_distribution"])),
        "expected_concussions": {name: float(e.expected) for name, e in score.expected_concussions.items()},
    }


def _rows(metrics: dict, rows: slice) -> dict:
    return {name: np.asarray(values)[rows] for name, values in metrics.items()}


def held_out_summary(design: Design, problem: DesignProblem, robust: RobustSettings) -> dict:
    """The sweep statistics of ``design`` on ``[robust] validation_samples`` random
    impacts, in chunks the size of the training batch, by the compiled function of
    ``helmetopt sweep --design`` (the sweep's solver and metrics), or on the 3-D model by
    its reporting evaluation (:func:`validation_solver`)."""
    r = robust
    batch = problem.batch
    if isinstance(design, LinerDesign):  # the liner's own 3-D sweep: random strikes anywhere on the shell
        return liner_held_out(design, batch, r).summary()
    if batch.model == "planar":
        metrics_for = sweep_metrics_for(lambda matrix: design.pads(matrix.location_index))
    else:  # the model it was optimised on; chunks of the batch's size, so one program
        metrics_for = lambda matrix: evaluate_design(design, batch.on(matrix).for_reporting())  # noqa: E731
    stats = run_sweep(
        batch.matrix, metrics_for, r.validation_samples, batch.num_tests, r.validation_seed, r.distribution(), False
    )
    return stats.summary()


def liner_held_out(liner: LinerDesign, batch: MatrixBatch, robust: RobustSettings):
    """The 3-D sweep (:func:`~helmetopt.scenarios.sweep3d.run_sweep3d`) of ``liner`` on
    ``[robust] validation_samples`` random 3-D strikes of ``validation_seed`` (speeds
    from ``[robust]``'s distribution), in chunks the size of the training batch, by the
    batch's reporting solver: the held-out check of a liner study, and of
    ``helmetopt sweep --design`` of its design file with the same samples, seed and chunk."""
    r = robust
    model = liner_impactor3d(batch.matrix, liner.elements(*liner_shear()), batch.impactor.helmet)
    metrics_for = sweep_metrics3d_for(model, batch.for_reporting().solver)
    distribution = Impact3DDistribution(r.distribution())
    return run_sweep3d(metrics_for, r.validation_samples, batch.num_tests, r.validation_seed, distribution, False)


def validation_solver(batch: MatrixBatch):
    """The solver of the held-out check: the sweep's on the planar model, the batch's
    own on the 3-D model (which the sweep does not simulate)."""
    return SWEEP_SOLVER if batch.model == "planar" else batch.for_reporting().solver


def run_study(
    settings: StudySettings,
    start: Callable | None = None,
    checkpoint: Path | None = None,
    progress: Callable[[str], None] = lambda line: None,
    region_names: tuple[str, ...] | None = None,
) -> DesignStudy:
    """Optimise the design ``settings`` describe and score it; ``start`` and
    ``region_names`` (a starting liner's) as in
    :func:`~helmetopt.optimize.problem.build_problem`. Raises :class:`SolverFailure` if
    the reporting solver fails on the result. Ctrl-C raises
    :class:`~helmetopt.optimize.checkpoint.OptimizationInterrupted` naming the phase
    it stopped (building the problem, iterating, scoring)."""
    progress("optimize: scoring the starting design (the first run compiles the step; later runs load it)")
    try:
        problem = build_problem(settings, start, region_names)
    except KeyboardInterrupt:
        raise OptimizationInterrupted(None, checkpoint, "setup") from None
    result = optimize(
        problem.design,
        problem.spec,
        problem.objective,
        problem.training_batch,
        settings.optimizer,
        checkpoint,
        settings.fingerprint(),
        progress,
        problem.constraints,
    )
    try:
        return _scored(problem, result, settings, progress)
    except KeyboardInterrupt:
        raise OptimizationInterrupted(result.iterations, checkpoint, "scoring") from None


def _scored(problem: DesignProblem, result: OptimizationResult, settings: StudySettings, progress) -> DesignStudy:
    """The study of ``result``: every design scored by the reporting solver."""
    progress("scoring the start, optimised and closed-form designs with the reporting solver")
    batch, objective = problem.training_batch, problem.objective
    trained = {
        label: design_metrics(design, problem.spec, objective, problem.constraints, batch)
        for label, design in (("initial", problem.design), ("final", result.design))
    }
    report = problem.batch.for_reporting()
    if report is problem.batch:
        # The training solver is the reporting one (the drop): the step's compiled
        # evaluation gives the reported metrics, instead of compiling a forward pass.
        closed_form = design_metrics(problem.closed_form, problem.spec, objective, problem.constraints, batch)
        reported = {**trained, "closed_form": closed_form}
    else:
        designs = {"initial": problem.design, "final": result.design, "closed_form": problem.closed_form}
        reported = {label: evaluate_design(design, report) for label, design in designs.items()}
    _check_results(problem, result, reported)
    constraint_rows = problem.constraints.report(
        reported["final"], result.design, result.multipliers, problem.design_names, problem.scenarios
    )
    for row in constraint_rows:  # the main scenario's ceilings; the design's own limits read no scenario
        row.setdefault("scenario", settings.main_scenario if row["name"] in CEILING_METRICS else None)
    violation = worst_violation(constraint_rows)
    summary = {
        "objective_initial": float(objective.value(trained["initial"], problem.design, batch)),
        "objective_final": float(objective.value(trained["final"], result.design, batch)),
        "objective_terms": list(objective.names),
        "objective_term_scenarios": [split_name(name)[0] or settings.main_scenario for name in objective.names],
        "objective_terms_initial": np.asarray(objective.aggregated(trained["initial"], problem.design, batch)).tolist(),
        "objective_terms_final": np.asarray(objective.aggregated(trained["final"], result.design, batch)).tolist(),
        "objective_solver": batch.solver.record(),
        "iterations": result.iterations,
        "stop_reason": result.stop_reason,
        "solver": report.solver.record(),
        "tests": {
            "speed_m_s": np.asarray(batch.speed_m_s).tolist(),
            "location": [batch.location_names[i] for i in np.asarray(batch.location_index)],
        },
        "metrics_initial": metrics_table(reported["initial"]),
        "metrics_final": metrics_table(reported["final"]),
        "constraints": constraint_rows,
        "constraints_feasible": violation is None,
        "worst_violation": violation,
        "augmented_lagrangian": {
            "penalty": result.penalty,
            "training_max_residual": result.max_violation,
            "solver_margin": problem.constraints.solver_margin,
        },
    }
    if isinstance(problem.batch, MatrixBatch):
        summary |= _matrix_scores(problem, result, reported, settings, progress)
    return DesignStudy(problem, result, summary)


def _check_results(problem: DesignProblem, result: OptimizationResult, reported: dict) -> None:
    """:class:`SolverFailure` if any reported design's metrics break a rule of
    :func:`~helmetopt.scenarios.result_checks.result_problems`."""
    batch = problem.batch
    index = np.asarray(batch.location_index)
    labels = [f"{batch.location_names[i]} @ {v:g} m/s" for i, v in zip(index, np.asarray(batch.speed_m_s))]
    designs = {"final": result.design, "initial": problem.design, "closed_form": problem.closed_form}
    names = {"final": "the optimised design", "initial": "the starting design", "closed_form": "the closed-form design"}
    for label, metrics in reported.items():
        strokes = batch.stroke_limits_m(designs[label].max_stroke_m())
        main = {name: value for name, value in metrics.items() if split_name(name)[0] is None}
        problems = result_problems(main, labels, strokes, batch.impact_energy_J())
        for scenario_name, scenario in problem.scenarios.scenarios.items():  # the named ones: their rows
            rows = {
                metric: value
                for name, value in metrics.items()
                for prefix, metric in [split_name(name)]
                if prefix == scenario_name
            }
            if rows:
                problems += result_problems(rows, scenario.labels(problem.design_names))
        if problems:
            raise SolverFailure(problems_text(problems, names[label]))


def _matrix_scores(problem, result, reported: dict, settings: StudySettings, progress) -> dict:
    """Scores on the 24 NFL tests, on the whole training set, and held out."""
    r = settings.robust
    nfl_tests = problem.batch.num_tests - r.samples  # the matrix's own tests come first
    scores = {f"score_{label}": headline_score(_rows(m, slice(0, nfl_tests))) for label, m in reported.items()}
    out = scores | {
        "training_set": {"nfl_tests": nfl_tests, "random_impacts": r.samples, "seed": r.seed if r.samples else None}
    }
    if r.samples:
        out["score_training_set"] = {
            label: headline_score(reported[label]) for label in ("final", "closed_form", "initial")
        }
    if r.validation_samples:
        progress(f"held-out check: {r.validation_samples} random impacts (seed {r.validation_seed}) per design")
        designs = {"final": result.design, "closed_form": problem.closed_form}
        out["validation"] = {
            "samples": r.validation_samples,
            "seed": r.validation_seed,
            "chunk": problem.batch.num_tests,
            "solver": validation_solver(problem.batch).record(),
            "model": problem.batch.model,
            "impacts": "random 3-D strikes on the shell (helmetopt.scenarios.sampling3d)"
            if isinstance(problem.design, LinerDesign)
            else "random impacts at the matrix's locations (helmetopt.scenarios.sampling)",
            "designs": {label: held_out_summary(design, problem, r) for label, design in designs.items()},
        }
    return out
