"""Closed-form validation of the design optimiser (issue 5, part 5).

A rigid 4.54 kg head is dropped at 5.5, 7.4 and 9.3 m/s onto one fluid damper of fixed
stroke D = 40 mm; the objective is the peak force (smooth), with no stroke penalty;
the optimiser starts from a near-constant-area orifice. The constant-force optimum is
``A_o(s) = sqrt(2 k_h (D - s) / M)`` with force ``M v0^2 / (2D)`` at every speed
(paper eq. 7). Writes experiments/out/closed_form_validation.{json,png}.

    python experiments/closed_form_validation.py [--iterations N] [--knots N]
"""

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import equinox as eqx
import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.io.plots import plot_force_stroke, plot_schedule
from helmetopt.optimize.closed_form_check import STROKE_M, closed_form_settings, constant_force_errors
from helmetopt.optimize.loop import optimize
from helmetopt.optimize.problem import build_problem

OUT = Path(__file__).parent / "out"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=600)
    parser.add_argument("--knots", type=int, default=10)
    parser.add_argument("--sharpness", type=float, default=200.0)
    parser.add_argument("--learning-rate", type=float, default=0.05)
    args = parser.parse_args()
    config = closed_form_settings(args.knots, args.iterations, args.sharpness, args.learning_rate)
    problem = build_problem(config)
    start = time.perf_counter()
    result = optimize(
        problem.design,
        problem.spec,
        problem.objective,
        problem.training_batch,
        config.optimizer,
        progress=lambda line: print(line, file=sys.stderr),
    )
    errors = constant_force_errors(result.design, problem.batch)
    report = {
        "iterations": result.iterations,
        "wall_s": time.perf_counter() - start,
        "objective_initial": result.objective_initial,
        "objective_final": result.objective_final,
        **errors,
        "knot_areas_m2": np.asarray(result.design.knot_areas_m2())[0].tolist(),
        "config": dataclasses.asdict(config),
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "closed_form_validation.json").write_text(json.dumps(report, indent=2) + "\n")
    stroke = np.linspace(0, STROKE_M, 200)
    k_h, mass = config.design.hydraulic_constant_N_s2_m2, config.scenario.rigid_mass_kg
    plot_schedule(
        OUT / "closed_form_schedule.png",
        {
            "initial (near-constant)": (stroke, np.asarray(problem.design.location_area_m2(0, stroke))),
            "optimised": (stroke, np.asarray(result.design.location_area_m2(0, stroke))),
            "closed form sqrt(2 k_h (D-s)/M)": (stroke, np.sqrt(2 * k_h * (STROKE_M - stroke) / mass)),
        },
    )
    batch = problem.batch
    trajectories = eqx.filter_jit(batch.trajectories)(result.design.pads(batch.location_index))
    traces, levels = {}, {}
    for t, speed in enumerate(np.asarray(batch.speed_m_s)):
        during = np.asarray(trajectories.time_s[t]) <= float(trajectories.impact_duration_s[t])
        traces[f"{speed:g} m/s"] = (
            np.asarray(trajectories.stroke_m[t])[during],
            np.asarray(trajectories.force_N[t])[during],
        )
        levels[f"{speed:g}"] = mass * speed**2 / (2 * STROKE_M)
    plot_force_stroke(OUT / "closed_form_validation.png", traces, levels)
    print(json.dumps({k: report[k] for k in ("iterations", "flatness", "peak_ratio", "objective_final")}))


if __name__ == "__main__":
    main()
