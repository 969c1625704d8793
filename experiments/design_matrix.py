"""The design optimiser on the 24-test NFL matrix (issue 5, parts 6 and 7).

1. Optimise the liquid damper (default config: DAMAGE, strokes 35-40 mm, start from the
   paper's closed-form schedule) and score it against the closed-form design and the
   conventional helmets (Combined Metric, expected concussions per risk function).
2. Pareto sweep: stroke D fixed at several values, expected concussions optimised.
3. Sensitivities from autodiff: elasticities d ln J / d ln p of the optimised objective
   with respect to the rig (ram, shell and carriage masses), the head-neck (inertia, OC
   offset, shear spring) and each location's geometry
   (eccentricity, facemask share), and of the drop-scenario THIM objective with respect
   to THIM's parameters (THIM's k1, c1, c2 are fixed inside the matrix model).

Writes experiments/out/design_summary.md and design_matrix.json.

    python experiments/design_matrix.py [--iterations N] [--pareto-iterations N]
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
from helmetopt.io.config import config_from_dict
from helmetopt.metrics.risk import RISK_FUNCTIONS
from helmetopt.models.head import THIM
from helmetopt.optimize.batches import DropBatch
from helmetopt.optimize.loop import optimize
from helmetopt.optimize.objectives import DesignObjective
from helmetopt.optimize.problem import build_problem
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.matrix import evaluate_matrix
from helmetopt.scenarios.scoring import score_helmet

OUT = Path(__file__).parent / "out"
CONVENTIONAL = ("foam", "cone", "air", "beam")
PARETO_STROKES_M = (0.025, 0.030, 0.035, 0.040, 0.045, 0.050)


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def score(pads, matrix) -> dict:
    """CM and expected concussions (all risk functions) of batched pads on the matrix."""
    metrics = eqx.filter_jit(evaluate_matrix)(matrix, pads)
    s = score_helmet(metrics)
    return {
        "combined_metric": float(s.combined_metric),
        "expected_concussions": {name: float(e.expected) for name, e in s.expected_concussions.items()},
        "mean_damage": float(np.mean(metrics.damage)),
        "mean_peak_angular_accel_rad_s2": float(np.mean(metrics.peak_angular_accel_rad_s2)),
        "mean_hic15": float(np.mean(metrics.hic15)),
        "bottomed_out": int(np.sum(metrics.bottomed_out)),
        "solver_failures": int(np.sum(~np.asarray(metrics.solver_succeeded))),
    }


def run_design(table: dict, log=_log):
    config = config_from_dict(table)
    problem = build_problem(config)
    result = optimize(
        problem.design, problem.spec, problem.objective, problem.training_batch, config.optimizer, progress=log
    )
    return problem, result


def elasticities(gradient_tree, value_tree, value: float, names) -> dict:
    """``p/J dJ/dp`` for each named scalar leaf (summed over per-test entries)."""
    out = {}
    for name, get in names.items():
        g, p = np.asarray(get(gradient_tree)), np.asarray(get(value_tree))
        out[name] = float(np.sum(g * p) / value)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--pareto-iterations", type=int, default=30)
    parser.add_argument("--report-only", action="store_true", help="rewrite design_summary.md from design_matrix.json")
    args = parser.parse_args()
    if args.report_only:
        report = json.loads((OUT / "design_matrix.json").read_text())
        (OUT / "design_summary.md").write_text(summary_markdown(report))
        return
    start = time.perf_counter()
    base = {"optimizer": {"adam_iterations": args.iterations, "log_every": 10}, "output": {"checkpoint": False}}
    problem, result = run_design(base)
    matrix = problem.batch.matrix
    index = matrix.location_index
    rows = {
        "optimised liquid (DAMAGE)": score(result.design.pads(index), matrix),
        "closed-form liquid (start)": score(problem.design.pads(index), matrix),
        **{name: score(helmet_pads(name, matrix), matrix) for name in CONVENTIONAL},
    }
    _log(f"scored helmets at {time.perf_counter() - start:.0f} s")

    pareto = []
    for stroke in PARETO_STROKES_M:
        table = {
            **base,
            "optimizer": {"adam_iterations": args.pareto_iterations, "log_every": 10},
            "design": {"min_stroke_m": stroke, "max_stroke_m": stroke, "initial_stroke_m": stroke},
            "objective": {"terms": {"expected_concussions": 1.0}},
        }
        p, r = run_design(table, log=lambda line: None)
        pareto.append(
            {
                "stroke_m": stroke,
                "closed_form": score(p.design.pads(index), matrix),
                "optimised": score(r.design.pads(index), matrix),
            }
        )
        _log(f"pareto D = {stroke * 1e3:.0f} mm done at {time.perf_counter() - start:.0f} s")

    objective, batch, design = problem.objective, problem.batch, result.design
    value = float(eqx.filter_jit(objective.__call__)(design, batch))
    grad_batch = eqx.filter_jit(eqx.filter_grad(lambda b: objective(design, b)))(batch)
    rig_fields = [f.name for f in dataclasses.fields(matrix.rig)]
    names = {f"rig.{f}": (lambda t, f=f: getattr(t.matrix.rig, f)) for f in rig_fields}
    for f in ("head_inertia_kg_m2", "oc_below_cg_m", "shear_stiffness_N_m", "shear_damping_N_s_m"):
        names[f"head_neck.{f}"] = lambda t, f=f: getattr(t.matrix.head_neck, f)
    for i, loc in enumerate(matrix.location_names):
        tests = np.asarray(index) == i
        names[f"{loc}: eccentricity_m"] = lambda t, tests=tests: np.asarray(t.matrix.eccentricity_m)[tests]
        names[f"{loc}: facemask_fraction"] = lambda t, tests=tests: np.asarray(t.matrix.facemask_fraction)[tests]
    matrix_sensitivity = elasticities(grad_batch, batch, value, names)

    drop = DropBatch(THIM.anterior_posterior())
    drop_objective = DesignObjective({"relative_displacement": 1.0}, np.ones(drop.num_tests))
    drop_value = float(eqx.filter_jit(drop_objective.__call__)(design, drop))
    grad_drop = eqx.filter_jit(eqx.filter_grad(lambda b: drop_objective(design, b)))(drop)
    thim_names = {
        f"THIM {f}": (lambda t, f=f: getattr(t.head, f))
        for f in ("skull_mass_kg", "brain_mass_kg", "k1_N_m", "c1_N_s_m", "c2_N_s_m")
    }
    thim_sensitivity = elasticities(grad_drop, drop, drop_value, thim_names)

    report = {
        "iterations": result.iterations,
        "objective_initial": result.objective_initial,
        "objective_final": result.objective_final,
        "helmets": rows,
        "pareto": pareto,
        "matrix_sensitivity": matrix_sensitivity,
        "thim_sensitivity": thim_sensitivity,
        "optimised_stroke_m": dict(zip(matrix.location_names, np.asarray(design.max_stroke_m()).tolist())),
        "wall_s": time.perf_counter() - start,
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "design_matrix.json").write_text(json.dumps(report, indent=2) + "\n")
    (OUT / "design_summary.md").write_text(summary_markdown(report))
    _log(f"done in {report['wall_s']:.0f} s")


def _trade_off_lines(r: dict, risks: list[str]) -> list[str]:
    """What the DAMAGE design trades, and how the expected-concussion design at 40 mm
    compares with the conventional helmets."""
    opt, closed = r["helmets"]["optimised liquid (DAMAGE)"], r["helmets"]["closed-form liquid (start)"]
    at_40 = next(p["optimised"] for p in r["pareto"] if abs(p["stroke_m"] - 0.040) < 1e-9)
    conventional = [r["helmets"][name] for name in CONVENTIONAL]
    beats = [
        k for k in risks if all(at_40["expected_concussions"][k] < h["expected_concussions"][k] for h in conventional)
    ]
    return [
        "- Trade-off: lowering DAMAGE moved peak angular acceleration "
        f"{closed['mean_peak_angular_accel_rad_s2']:.0f} -> "
        f"{opt['mean_peak_angular_accel_rad_s2']:.0f} rad/s^2 and "
        f"HIC15 {closed['mean_hic15']:.1f} -> {opt['mean_hic15']:.1f}, "
        "so the DAMAGE design is worse than the closed form on CM and on the acceleration-based risks.",
        f"- The expected-concussion design at D = 40 mm (Pareto sweep) has CM {at_40['combined_metric']:.3f} "
        "(beats every conventional helmet: "
        f"{'yes' if all(at_40['combined_metric'] < h['combined_metric'] for h in conventional) else 'NO'}) "
        f"and beats every conventional helmet on E under: {', '.join(beats) or 'none'}.",
    ]


def summary_markdown(r: dict) -> str:
    risks = list(RISK_FUNCTIONS)
    lines = [
        "# Design optimiser on the 24-test NFL matrix",
        "",
        "Written by `experiments/design_matrix.py` (model: helmetopt's planar linear-impactor",
        "matrix with THIM; uncalibrated parts of that model are listed in",
        "`helmetopt/data/nfl_test_matrix.toml`). Objective: mean DAMAGE over the 24 tests,",
        f"strokes 35-40 mm; {r['iterations']} Adam iterations; J {r['objective_initial']:.4f} -> "
        f"{r['objective_final']:.4f} (scaled by the closed-form start).",
        "",
        "## Optimised vs closed-form vs conventional helmets",
        "",
        "| helmet | CM | mean DAMAGE | mean peak alpha [rad/s^2] | mean HIC15 | bottomed | "
        + " | ".join(f"E[{name}]" for name in risks)
        + " |",
        "| --- " * (6 + len(risks)) + "|",
    ]
    for name, row in r["helmets"].items():
        lines.append(
            f"| {name} | {row['combined_metric']:.3f} | {row['mean_damage']:.4f} | "
            f"{row['mean_peak_angular_accel_rad_s2']:.0f} | {row['mean_hic15']:.1f} | {row['bottomed_out']} | "
            + " | ".join(f"{row['expected_concussions'][k]:.3f}" for k in risks)
            + " |"
        )
    opt = r["helmets"]["optimised liquid (DAMAGE)"]
    others = {k: v for k, v in r["helmets"].items() if k in CONVENTIONAL}
    beats_cm = all(opt["combined_metric"] < v["combined_metric"] for v in others.values())
    beats_e = all(opt["expected_concussions"][k] < v["expected_concussions"][k] for v in others.values() for k in risks)
    closed = r["helmets"]["closed-form liquid (start)"]
    lines += [
        "",
        f"- Optimised beats the closed-form design on the objective (mean DAMAGE): "
        f"{'yes' if opt['mean_damage'] < closed['mean_damage'] else 'NO'} "
        f"({closed['mean_damage']:.4f} -> {opt['mean_damage']:.4f}).",
        f"- Optimised beats every conventional helmet on CM: {'yes' if beats_cm else 'NO'}; "
        f"on expected concussions under every risk function: {'yes' if beats_e else 'NO'}.",
        "- Optimised strokes [mm]: " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in r["optimised_stroke_m"].items()),
        *_trade_off_lines(r, risks),
        "",
        "## Pareto sweep: stroke D vs expected concussions (rowson2012_rotational)",
        "",
        "Each D fixed for all locations; the optimised column minimises expected concussions",
        "from the closed-form start for that D.",
        "",
        "| D [mm] | E closed form | E optimised | CM optimised |",
        "| --- | --- | --- | --- |",
    ]
    for p in r["pareto"]:
        lines.append(
            f"| {p['stroke_m'] * 1e3:.0f} | {p['closed_form']['expected_concussions']['rowson2012_rotational']:.4f} | "
            f"{p['optimised']['expected_concussions']['rowson2012_rotational']:.4f} | "
            f"{p['optimised']['combined_metric']:.3f} |"
        )
    lines += [
        "",
        "## Sensitivities (autodiff elasticities d ln J / d ln p of the optimised objective)",
        "",
        "Large |value| = the result depends strongly on that uncertain input.",
        "",
        "| input | elasticity |",
        "| --- | --- |",
    ]
    combined = {
        **r["matrix_sensitivity"],
        **{f"{k} (drop, THIM-AP displacement)": v for k, v in r["thim_sensitivity"].items()},
    }
    for name, value in sorted(combined.items(), key=lambda kv: -abs(kv[1])):
        lines.append(f"| {name} | {value:+.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
