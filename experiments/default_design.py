"""The main job's acceptance check: the README's first command (``helmetopt optimize``,
built-in default), then ``helmetopt evaluate`` on its design, on the closed-form design
it writes beside it and on every conventional helmet, and ``helmetopt sweep --design``
on the held-out set for the design and the closed form.

Writes experiments/out/default_design.md (the results tables of docs/validation.md) and
default_design.json (every figure, and for each headline measure whether the design
beats every other helmet). Run: python experiments/default_design.py  (about 5 minutes
on two quiet cores; the run's own output folder is experiments/out/default_run/);
``--report-only`` rewrites the tables from default_design.json.
"""

import contextlib
import io
import json
import sys
import time
from pathlib import Path

from helmetopt.cli.main import main
from helmetopt.scenarios.helmets import CONVENTIONAL_HELMETS

OUT = Path(__file__).parent / "out"
RUN = OUT / "default_run"
SATURATION_FRACTION = 0.99
"""A risk function is saturated when every helmet's expected count is at least this
fraction of the tests (issue 15's definition): it cannot rank helmets."""


def _cli(*args: str) -> dict:
    """``helmetopt ARGS --json`` in this process; its one JSON object."""
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main([*args, "--json"])
    if code:
        raise SystemExit(f"helmetopt {' '.join(args)} exited {code}")
    return json.loads(stdout.getvalue())


def _headline(evaluation: dict) -> dict:
    tests = evaluation["tests"]
    mean = lambda key: sum(t[key] for t in tests) / len(tests)  # noqa: E731
    return {
        "combined_metric": evaluation["combined_metric"],
        "mean_damage": mean("damage"),
        "mean_peak_angular_accel_rad_s2": mean("peak_angular_accel_rad_s2"),
        "mean_hic15": mean("hic15"),
        "expected_concussions": {k: v["expected"] for k, v in evaluation["expected_concussions"].items()},
        "num_tests": len(tests),
    }


def main_check() -> dict:
    start = time.perf_counter()
    sys.stderr.write("default_design: helmetopt optimize (the README's first command)\n")
    run = _cli("optimize", "--out", str(RUN), "--no-resume")
    run_s = time.perf_counter() - start
    helmets = {"optimised": _headline(_cli("evaluate", "--helmet", "liquid", "--design", run["design_file"]))}
    helmets["closed form"] = _headline(
        _cli("evaluate", "--helmet", "liquid", "--design", str(RUN / "closed_form.json"))
    )
    for name in CONVENTIONAL_HELMETS:
        sys.stderr.write(f"default_design: helmetopt evaluate --helmet {name}\n")
        helmets[name] = _headline(_cli("evaluate", "--helmet", name))
    v = run["validation"]
    sweep_args = ("--samples", str(v["samples"]), "--seed", str(v["seed"]), "--chunk", str(v["chunk"]))
    held_out = {}
    for label, path in (("optimised", run["design_file"]), ("closed form", str(RUN / "closed_form.json"))):
        sys.stderr.write(f"default_design: helmetopt sweep --design {path}\n")
        held_out[label] = _cli("sweep", "--design", path, *sweep_args, "--out", str(RUN / f"sweep_{label[:6]}"))
    verdict = _verdict(helmets, held_out)
    result = {"run_s": run_s, "matrix": helmets, "held_out": held_out, "verdict": verdict, "optimize": run}
    (OUT / "default_design.json").write_text(json.dumps(result, indent=2) + "\n")
    (OUT / "default_design.md").write_text(_markdown(helmets, held_out, verdict, run_s, run))
    return result


def _verdict(helmets: dict, held_out: dict) -> dict:
    """Per headline measure: does the optimised design beat every other helmet?"""
    ours = helmets["optimised"]
    others = {k: h for k, h in helmets.items() if k != "optimised"}
    verdict = {}
    for key in ("combined_metric", "mean_damage", "mean_peak_angular_accel_rad_s2"):
        verdict[key] = all(ours[key] < h[key] for h in others.values())
    for name, value in ours["expected_concussions"].items():
        saturated = all(
            h["expected_concussions"][name] >= SATURATION_FRACTION * h["num_tests"] for h in helmets.values()
        )
        verdict[f"E {name}"] = (
            "saturated" if saturated else all(value < h["expected_concussions"][name] for h in others.values())
        )
    mine, closed = held_out["optimised"], held_out["closed form"]
    verdict["held-out mean DAMAGE"] = mine["metrics"]["damage"]["mean"] < closed["metrics"]["damage"]["mean"]
    for name, value in mine["expected_concussions_per_1000_impacts"].items():
        other = closed["expected_concussions_per_1000_impacts"][name]
        saturated = min(value, other) >= 1000 * SATURATION_FRACTION
        verdict[f"held-out E/1000 {name}"] = "saturated" if saturated else value < other
    return verdict


def _certification_and_strain(run: dict) -> list[str]:
    """The run's drop-certification verdict and MPS95 of the design and its start (from
    optimize's own summary)."""
    lines = []
    for row in run["constraints"]:
        if "drops" in row:
            failed = [d["drop"] for d in row["drops"] if not d["passed"]]
            verdict = "every drop passes" if not failed else f"FAILS on {', '.join(failed)}"
            lines.append(
                f"Drop certification ({row['name']}): {len(row['drops'])} drops (heads x locations x speeds), "
                f"worst {row['value']:.1f} against the limit {row['limit']:g} ({row['worst_drop']}): {verdict}."
            )
    final, closed = run.get("score_final", {}), run.get("score_closed_form", {})
    if "mean_mps95" in final:
        lines.append(
            f"Mean MPS95 (KTH-trained network) over the 24 tests: optimised {final['mean_mps95']:.4f}, "
            f"closed form {closed['mean_mps95']:.4f}."
        )
    return lines


def _markdown(helmets: dict, held_out: dict, verdict: dict, run_s: float, run: dict | None = None) -> str:
    risks = list(helmets["optimised"]["expected_concussions"])
    head = "| helmet | CM | mean DAMAGE | mean peak alpha [rad/s^2] | mean HIC15 | " + " | ".join(
        f"E {r}" for r in risks
    )
    lines = [
        "# Default design against the closed form and the conventional helmets",
        "",
        f"`helmetopt optimize` (built-in default) took {run_s:.0f} s here; figures from `helmetopt evaluate`",
        "(reporting solver) on the 24-test matrix, and from `helmetopt sweep --design` on the held-out set.",
        "",
        head + " |",
        "|" + "---|" * (5 + len(risks)),
    ]
    for name, h in helmets.items():
        cells = [
            f"{h['combined_metric']:.3f}",
            f"{h['mean_damage']:.4f}",
            f"{h['mean_peak_angular_accel_rad_s2']:.0f}",
            f"{h['mean_hic15']:.1f}",
            *(f"{h['expected_concussions'][r]:.3f}" for r in risks),
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "Held out (random impacts, not trained on):", ""]
    lines.append(
        "| design | mean DAMAGE | mean peak alpha [rad/s^2] | " + " | ".join(f"E/1000 {r}" for r in risks) + " |"
    )
    lines.append("|" + "---|" * (3 + len(risks)))
    for label, s in held_out.items():
        cells = [
            f"{s['metrics']['damage']['mean']:.4f}",
            f"{s['metrics']['peak_angular_accel_rad_s2']['mean']:.0f}",
            *(f"{s['expected_concussions_per_1000_impacts'][r]:.2f}" for r in risks),
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if run is not None:
        lines += ["", *_certification_and_strain(run)]
    lines += ["", "Does the optimised design beat every other row?", ""]
    lines += [f"- {key}: {value}" for key, value in verdict.items()]
    return "\n".join(lines) + "\n"


def report_only() -> dict:
    """Rewrite default_design.md and the verdict from default_design.json, without
    running anything (after a change to the report's layout or rules)."""
    result = json.loads((OUT / "default_design.json").read_text())
    result["verdict"] = _verdict(result["matrix"], result["held_out"])
    (OUT / "default_design.json").write_text(json.dumps(result, indent=2) + "\n")
    (OUT / "default_design.md").write_text(
        _markdown(result["matrix"], result["held_out"], result["verdict"], result["run_s"], result["optimize"])
    )
    return result


if __name__ == "__main__":
    outcome = report_only() if "--report-only" in sys.argv else main_check()
    print(json.dumps(outcome["verdict"], indent=2))
