"""The default design study on the 3-D impactor model (issue 30, item 7): ``helmetopt
optimize --model 3d`` with the built-in objective, constraints and starting design (the
closed form), which reports the optimised design, its closed-form start and the
conventional helmets, all simulated by the 3-D model (docs/model.md section 16.11).

Differences from experiments/default_design.py (the planar study), each for time:
``[robust] validation_samples`` (default 1200) is ``--validation`` (default 24, one
chunk of the batch's size: every held-out impact is a 3-D simulation), and ``--iterations``
Adam iterations (default 50, the built-in's). The run checkpoints every 10 iterations
in experiments/out/default_run3d/ and resumes from there when run again.

Writes experiments/out/default_design3d.md and default_design3d.json. Run:
python experiments/default_design3d.py [--iterations N] [--validation M]
(``--report-only`` rewrites the tables from default_design3d.json).

``--liner``: the default liner study instead (issue 31 item 3; ``optimize --liner``:
one helmet, the default liner's 25 dampers in 4 regions, every region's schedule and
stroke over the 24 tests; its start and closed-form reference is the default liner, eq.
7 per region; held out: the liner's 3-D sweep of ``--validation`` random strikes
anywhere on the shell), in experiments/out/default_run_liner/, reported as
default_liner.md and .json.
"""

import argparse
import contextlib
import csv
import io
import json
import sys
import time
from pathlib import Path

from helmetopt.cli.compare import MEAN_METRICS
from helmetopt.cli.main import main
from helmetopt.constants import TRAINING_SOLVERS_3D

OUT = Path(__file__).parent / "out"
RUN = OUT / "default_run3d"
"""The run's folder (``--tag T``: default_run3d_T, and the report's files likewise)."""
REPORT = "default_design3d"
SHOWN = ("mean_mps95", "mean_damage", "mean_peak_angular_accel_rad_s2", "mean_peak_angular_velocity_rad_s")
SHOWN += ("mean_hic15",)
MEASURES = {"combined_metric": "CM", **{key: MEAN_METRICS[key][1] for key in SHOWN}}
"""Headline score key -> its column (compare's labels)."""


SATURATION_FRACTION = 0.99
"""A risk function is saturated when every helmet's expected count is at least this
fraction of the tests (experiments/default_design.py's rule): it cannot rank helmets."""
LINER = False
"""``--liner``: the default liner study (module docstring)."""
SOLVER_3D = None
"""``--solver-3d``: the config's ``[scenario] solver_3d`` (None: the built-in default)."""


def _optimize(iterations: int, validation: int) -> tuple[dict, float]:
    """``helmetopt optimize --model 3d`` (``--liner``) in this process: its JSON summary,
    its wall time [s]."""
    RUN.mkdir(parents=True, exist_ok=True)
    config = RUN.parent / f"{REPORT}.toml"
    design = "[design]\nliner = true\n\n" if LINER else ""
    solver = f'solver_3d = "{SOLVER_3D}"\n' if SOLVER_3D else ""
    scenario = f'[scenario]\nmodel = "3d"\n{solver}\n'
    config.write_text(f"{scenario}{design}[robust]\nvalidation_samples = {validation}\n")
    stdout = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(stdout):
        code = main(["optimize", "--config", str(config), "--out", str(RUN), "--iterations", str(iterations), "--json"])
    if code:
        raise SystemExit(f"helmetopt optimize exited {code}")
    return json.loads(stdout.getvalue()), time.perf_counter() - start


def _iteration_times_s() -> list[float]:
    """Seconds per iteration from history.csv (its ``time_s`` column is cumulative)."""
    with open(RUN / "history.csv", newline="") as handle:
        times = [float(row["time_s"]) for row in csv.DictReader(handle)]
    return [b - a for a, b in zip(times, times[1:])]


def _solver_text(record: dict) -> str:
    """The training solver in words, from its record (the summary's ``objective_solver``)."""
    if record.get("step_s"):
        return f"{record['scheme']}, {1e6 * record['step_s']:g} us"
    return f"{record['scheme']}, rtol {record['rtol']:g}"


def _markdown(result: dict) -> str:
    run = result["optimize"]
    rows = {"optimised": run["score_final"], "closed form (start)": run["score_closed_form"]}
    rows |= run.get("conventional_helmets") or {}
    risks = list(run["score_final"]["expected_concussions"])
    title = (
        "Default liner (one helmet) on the 3-D impactor model" if LINER else "Default design on the 3-D impactor model"
    )
    command = "helmetopt optimize --liner" if LINER else "helmetopt optimize --model 3d"
    lines = [
        f"# {title}",
        "",
        f"`{command}` (built-in objective and constraints, {run['iterations']} Adam iterations, "
        f"stop: {run['stop_reason']}): {result['loop_s']:.0f} s in the loop on this host, "
        f"{result['median_iteration_s']:.1f} s per iteration (median; the first {result['first_iteration_s']:.0f} s), "
        f"{result['run_s']:.0f} s for the last optimize command in all (setup, compile, scoring; a resumed run's "
        "iterations are in the loop's time). Every figure is "
        f"the 3-D model's (trained and scored by {_solver_text(run['objective_solver'])}, 30 ms at 10 kHz), "
        "on the 24-test matrix.",
        "",
        "| helmet | " + " | ".join(MEASURES.values()) + " | " + " | ".join(f"E {name}" for name in risks) + " |",
        "|---|" + "---|" * (len(MEASURES) + len(risks)),
    ]
    for name, score in rows.items():
        expected = [f"{score['expected_concussions'][risk]:.4g}" for risk in risks]
        lines.append(f"| {name} | " + " | ".join([*(f"{score[key]:.5g}" for key in MEASURES), *expected]) + " |")
    lines += ["", "Optimised against every other row (lower is better): " + _verdict_text(rows, risks) + "."]
    lines += ["", f"Objective {run['objective_initial']:.5g} -> {run['objective_final']:.5g}:"]
    terms = zip(run["objective_term_labels"], run["objective_terms_initial"], run["objective_terms_final"])
    lines += [f"- {label}: {a:.5g} -> {b:.5g}" for label, a, b in terms]
    if run.get("validation"):
        v = run["validation"]
        final, closed = v["designs"]["final"], v["designs"]["closed_form"]
        lines += [
            "",
            f"Held out ({v['samples']} {v.get('impacts', 'random impacts')}, seed {v['seed']}, 3-D model): "
            "mean DAMAGE optimised "
            f"{final['metrics']['damage']['mean']:.4f}, closed form {closed['metrics']['damage']['mean']:.4f}; "
            f"mean MPS95 {final['metrics']['mps95']['mean']:.4f} and {closed['metrics']['mps95']['mean']:.4f}; "
            "expected concussions per 1000 impacts, optimised and closed form: "
            + "; ".join(
                f"{name} {value:.4g} and {closed['expected_concussions_per_1000_impacts'][name]:.4g}"
                for name, value in final["expected_concussions_per_1000_impacts"].items()
            )
            + ".",
        ]
    feasible = "every constraint holds" if run["constraints_feasible"] else "INFEASIBLE"
    lines += ["", f"Constraints: {feasible}."]
    return "\n".join(lines) + "\n"


def _verdict_text(rows: dict, risks: list[str]) -> str:
    """Per measure, whether the optimised row is below every other; a risk function that
    every row saturates (:data:`SATURATION_FRACTION` of the 24 tests) cannot rank them."""
    ours, others = rows["optimised"], [score for name, score in rows.items() if name != "optimised"]
    words = []
    for key, label in MEASURES.items():
        words.append(f"{label} {'yes' if all(ours[key] < other[key] for other in others) else 'NO'}")
    for risk in risks:
        values = [score["expected_concussions"][risk] for score in rows.values()]
        if min(values) >= SATURATION_FRACTION * 24:
            words.append(f"E {risk} saturated")
        else:
            beats = all(ours["expected_concussions"][risk] < other["expected_concussions"][risk] for other in others)
            words.append(f"E {risk} {'yes' if beats else 'NO'}")
    return ", ".join(words)


def run_study(iterations: int, validation: int) -> dict:
    run, run_s = _optimize(iterations, validation)
    steps = _iteration_times_s()
    history = list(csv.DictReader(open(RUN / "history.csv", newline="")))
    result = {
        "run_s": run_s,
        "first_iteration_s": float(history[0]["time_s"]) if history else float("nan"),
        "median_iteration_s": sorted(steps)[len(steps) // 2] if steps else float("nan"),
        "loop_s": float(history[-1]["time_s"]) if history else float("nan"),
        "optimize": run,
    }
    (OUT / f"{REPORT}.json").write_text(json.dumps(result, indent=2) + "\n")
    (OUT / f"{REPORT}.md").write_text(_markdown(result))
    return result


def report_only() -> dict:
    result = json.loads((OUT / f"{REPORT}.json").read_text())
    (OUT / f"{REPORT}.md").write_text(_markdown(result))
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--validation", type=int, default=24)
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--tag", default="", help="name the run's folder and report default_run3d_TAG, ...")
    parser.add_argument("--liner", action="store_true", help="the default liner study (module docstring)")
    parser.add_argument("--solver-3d", choices=TRAINING_SOLVERS_3D, help="the training solver (the built-in default)")
    args = parser.parse_args()
    SOLVER_3D = args.solver_3d
    if args.liner:
        LINER, RUN, REPORT = True, OUT / "default_run_liner", "default_liner"
    if args.tag:
        RUN, REPORT = RUN.parent / f"{RUN.name}_{args.tag}", f"{REPORT}_{args.tag}"
    outcome = report_only() if args.report_only else run_study(args.iterations, args.validation)
    sys.stdout.write((OUT / f"{REPORT}.md").read_text())
