"""Hostile and careless input against the CLI (in process) and the public API, counted
by the categories of issue 18: traceback, raw API exception, silently wrong answer,
data lost.

Run: ``python experiments/fuzz_cli.py`` (writes experiments/out/fuzz_cli.json; a few
minutes, most of it the few inputs that are accepted and computed).

Each case says whether the input must be refused (or that either answer is right: random
words, or a unit slip no bound can tell from a real value). A CLI case runs
``helmetopt.cli.main(argv)`` in a scratch folder with stdout and stderr captured:

- traceback: an exception other than SystemExit escapes, or stderr shows a traceback;
- silently wrong answer: an input that must be refused exits 0, or an accepted one
  prints a non-finite number or ``null`` in its JSON;
- messy refusal: a nonzero exit whose stderr is not one ``helmetopt: error:`` line;
- data lost: a file the case must leave alone (its input, an existing output, a held
  folder's contents) changed or vanished.

An API case calls a constructor or metric with a bad argument: a one-line ValueError
is right, another exception is a raw API exception, no exception a silently wrong
answer.
"""

import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import helmetopt  # noqa: F401  (float64)
from helmetopt.cli import main

OUT = Path(__file__).resolve().parent / "out" / "fuzz_cli.json"
BUDGET_S = 150
"""Longest a case may run (an accepted input that starts an optimisation is cut off)."""

VALID_DESIGN = {
    "knot_stroke_m": [0.0, 0.01, 0.02, 0.04],
    "area_m2": [4e-5, 3e-5, 2e-5, 1e-6],
    "k_h": 1.7e-6,
    "max_stroke_m": 0.04,
}
HOSTILE_NUMBERS = ["nan", "inf", "-inf", "-1", "0", "1e300", "-1e300", "1e-300", "", "abc", "0x10", "1,5", "5e", "--"]


class OverBudget(BaseException):
    """A case ran past :data:`BUDGET_S` (raised from SIGALRM)."""


def _alarm(signum, frame):
    raise OverBudget


def _digest(path: Path):
    if path.is_dir():
        return {p.name: _digest(p) for p in sorted(path.iterdir())}
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


OPTIONAL_KEYS = {"design_file", "cfc_class", "angular_velocity_cfc_class", "ci95"}
"""JSON keys whose ``null`` means "none given" (no design file, no CFC class, a risk
function published without a confidence interval), not a failed number."""


def _non_finite(value) -> bool:
    if value is None:
        return True
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, dict):
        return any(_non_finite(v) for k, v in value.items() if not (k in OPTIONAL_KEYS and v is None))
    if isinstance(value, list):
        return any(_non_finite(v) for v in value)
    return False


def run_cli(argv, refuse: bool, keep=()) -> tuple[str, str]:
    """(outcome, detail) of ``helmetopt argv``; ``keep`` are paths that must not change."""
    before = {str(p): _digest(Path(p)) for p in keep}
    out, err = io.StringIO(), io.StringIO()
    code, escaped = None, None
    signal.alarm(BUDGET_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(argv))
    except SystemExit as stop:
        code = stop.code
    except OverBudget:
        code = "over budget"
    except BaseException as error:  # noqa: BLE001  (what the fuzzing looks for)
        escaped = f"{type(error).__name__}: {error}".splitlines()[0][:300]
    finally:
        signal.alarm(0)
    lost = [p for p, digest in before.items() if _digest(Path(p)) != digest]
    stderr = err.getvalue()
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    error_lines = [line for line in lines if line.startswith("helmetopt: error:")]
    if lost:
        return "data lost", f"changed: {lost}; exit {code}; {stderr.strip()[:200]}"
    if escaped is not None:
        return "traceback", escaped
    if "Traceback (most recent call last)" in stderr:
        return "traceback", stderr.strip().splitlines()[-1][:300]
    if code == "over budget":
        return ("silently wrong answer" if refuse else "ok"), f"accepted, ran past {BUDGET_S} s"
    if code in (0, None):
        if refuse:
            return "silently wrong answer", f"exit 0: {out.getvalue().strip()[:200]}"
        if "--json" in argv:
            try:
                payload = json.loads(out.getvalue())
            except ValueError:
                return "silently wrong answer", f"--json output is not one JSON object: {out.getvalue()[:200]!r}"
            if _non_finite(payload):
                return "silently wrong answer", "a non-finite number or null in the JSON"
        return "ok", "accepted"
    if len(error_lines) != 1 or len([line for line in lines if not line.startswith("\r")]) > len(error_lines) + 8:
        return "messy refusal", f"exit {code}: {stderr.strip()[-300:]}"
    if not refuse:
        return "refused a valid input", f"exit {code}: {error_lines[0][:300]}"
    return "ok", f"exit {code}: {error_lines[0][:200]}"


def run_api(call, refuse: bool = True) -> tuple[str, str]:
    expect_nan = refuse == "nan"
    try:
        result = call()
        if hasattr(result, "block_until_ready"):
            result.block_until_ready()
    except ValueError as error:
        text = str(error)
        if "\n" in text.strip() or not text:
            return "raw API exception", f"multi-line or empty ValueError: {text[:200]!r}"
        return "ok", text[:200]
    except Exception as error:  # noqa: BLE001
        return "raw API exception", f"{type(error).__name__}: {str(error).splitlines()[0][:200] if str(error) else ''}"
    if expect_nan:
        value = float(np.asarray(result))
        return ("ok", "NaN") if math.isnan(value) else ("silently wrong answer", f"returned {value} for NaN input")
    if refuse:
        shown = np.asarray(result).tolist() if hasattr(result, "shape") else repr(result)[:100]
        return "silently wrong answer", f"no error; returned {shown!s:.150}"
    return "ok", "accepted"


# --- cases -------------------------------------------------------------------------------

FIT = ["fit-pad", "drop.csv", "--pad", "foam", "--speed", "3", "--stroke", "0.02"]
FLAG_CASES = {
    # command argv with {} where the hostile value goes, and values that are legitimately accepted
    "drop --speed": (["drop", "--speed", "{}", "--stroke", "0.04", "--json"], set()),
    "drop --stroke": (["drop", "--speed", "5", "--stroke", "{}", "--json"], set()),
    "drop --mass": (["drop", "--speed", "5", "--stroke", "0.04", "--pad", "foam", "--mass", "{}", "--json"], set()),
    "drop --area": (["drop", "--speed", "5", "--stroke", "0.04", "--pad", "foam", "--area", "{}", "--json"], set()),
    "ocp --speed": (["ocp", "--direction", "ap", "--speed", "{}", "--stroke", "0.04", "--json"], set()),
    "ocp --stroke": (["ocp", "--direction", "ap", "--speed", "5", "--stroke", "{}", "--json"], set()),
    "ocp --nodes": (["ocp", "--direction", "ap", "--speed", "5", "--stroke", "0.04", "--nodes", "{}", "--json"], set()),
    "sweep --samples": (["sweep", "--samples", "{}", "--chunk", "8", "--out", "sw", "--json"], set()),
    "sweep --chunk": (["sweep", "--samples", "8", "--chunk", "{}", "--out", "sw", "--json"], set()),
    "sweep --seed": (["sweep", "--samples", "8", "--chunk", "8", "--seed", "{}", "--out", "sw", "--json"], {"0"}),
    "sweep --median-speed": (["sweep", "--samples", "8", "--chunk", "8", "--median-speed", "{}", "--out", "sw"], set()),
    "sweep --speed-log-sd": (["sweep", "--samples", "8", "--chunk", "8", "--speed-log-sd", "{}", "--out", "sw"], set()),
    "sweep --min-speed": (["sweep", "--samples", "8", "--chunk", "8", "--min-speed", "{}", "--out", "sw"], set()),
    "sweep --max-speed": (["sweep", "--samples", "8", "--chunk", "8", "--max-speed", "{}", "--out", "sw"], set()),
    "sweep --processes": (["sweep", "--samples", "8", "--chunk", "8", "--processes", "{}", "--out", "sw"], set()),
    "optimize --iterations": (["optimize", "--iterations", "{}", "--out", "opt", "--json"], {"0"}),
    "optimize --stroke": (["optimize", "--stroke", "{}", "--iterations", "1", "--out", "opt", "--json"], set()),
    "pareto --points": (["pareto", "--points", "{}", "--iterations", "1", "--out", "par"], set()),
    "pareto --from": (["pareto", "--from", "{}", "--iterations", "1", "--out", "par"], set()),
    "pareto --to": (["pareto", "--to", "{}", "--iterations", "1", "--out", "par"], set()),
    "pareto --iterations": (["pareto", "--iterations", "{}", "--out", "par"], set()),
    "export-lsdyna --first-id": (["export-lsdyna", "valid.json", "-o", "ids.k", "--force", "--first-id", "{}"], set()),
    "fit-pad --speed": (["fit-pad", "drop.csv", "--pad", "foam", "--speed", "{}", "--stroke", "0.02"], set()),
    "fit-pad --stroke": (["fit-pad", "drop.csv", "--pad", "foam", "--speed", "3", "--stroke", "{}"], set()),
    "fit-pad --area": ([*FIT, "--area", "{}"], set()),
    "fit-pad --adam-steps": ([*FIT, "--adam-steps", "{}"], {"0"}),
    "fit-pad --lbfgs-steps": ([*FIT, "--lbfgs-steps", "{}"], {"0"}),
    "metrics --cfc": (["metrics", "--csv", "record.csv", "--cfc", "{}", "--json"], set()),
}  # fmt: skip

HEADER = "time_s,ax_g,ay_g,az_g,wx_rad_s,wy_rad_s,wz_rad_s\n"


def _record_rows(n=400, step_s=1e-4, scale=1.0, time_scale=1.0) -> str:
    t = np.arange(n) * step_s
    a = 80 * np.sin(np.pi * np.clip(t / 0.01, 0, 1)) * scale
    w = 20 * np.sin(np.pi * np.clip(t / 0.01, 0, 1))
    return "".join(
        f"{ti * time_scale},{ai},0.0,0.0,0.0,{wi},0.0\n" for ti, ai, wi in zip(t.tolist(), a.tolist(), w.tolist())
    )


def _with_cell(rows: list[str], text: str) -> str:
    """The record with row 100's linear acceleration replaced by ``text``."""
    cells = rows[100].split(",")
    return "".join(rows[:100]) + ",".join([cells[0], text, *cells[2:]]) + "".join(rows[101:])


def csv_cases(rng) -> dict:
    good = HEADER + _record_rows()
    rows = good.splitlines(keepends=True)
    cases = {
        "valid record": (good, False),
        "CRLF line ends": (good.replace("\n", "\r\n"), False),
        "UTF-8 BOM header": ("\ufeff" + good, False),
        "empty": ("", True),
        "header only": (HEADER, True),
        "two rows": ("".join(rows[:3]), True),
        "time in ms": (HEADER + _record_rows(time_scale=1e3), True),
        "a cell of 1e300": (_with_cell(rows, "1e300"), True),
        "a NaN cell": (_with_cell(rows, "nan"), True),
        "an inf cell": (_with_cell(rows, "inf"), True),
        "a text cell": (_with_cell(rows, "abc"), True),
        "a short row": ("".join(rows[:100]) + "0.5,1\n" + "".join(rows[101:]), True),
        "an extra field": ("".join(rows[:100]) + rows[100].rstrip("\n") + ",7\n" + "".join(rows[101:]), True),
        "non-uniform time": (HEADER + "".join(r for i, r in enumerate(rows[1:]) if i % 7 != 3), True),
        "decreasing time": (HEADER + "".join(reversed(rows[1:])), True),
        "semicolons": (good.replace(",", ";"), True),
        # An 80 g pulse written in m/s^2 peaks at 785 "g": a severe but possible impact, so no
        # magnitude bound can tell the slip (the reader refuses beyond 1e5 g); either answer is right.
        "accel in m/s^2 as g": (HEADER + _record_rows(scale=9.80665), None),
        "accel of 1e6 g": (HEADER + _record_rows(scale=1e6 / 80), True),
        "missing column": (good.replace("az_g", "zz"), True),
    }  # fmt: skip
    for k in range(12):
        cases[f"random bytes {k}"] = (bytes(rng.integers(0, 256, size=int(rng.integers(1, 400)), dtype=np.uint8)), True)
    return cases


def design_cases() -> dict:
    def changed(**changes):
        record = dict(VALID_DESIGN)
        for key, value in changes.items():
            if value is ...:
                record.pop(key)
            else:
                record[key] = value
        return json.dumps(record)

    return {
        "valid": (json.dumps(VALID_DESIGN), False),
        "k_h NaN": (changed(k_h=float("nan")), True),
        "k_h inf": (changed(k_h=float("inf")), True),
        "k_h 0": (changed(k_h=0), True),
        "k_h true": (changed(k_h=True), True),
        "k_h string": (changed(k_h="1e-6"), True),
        "k_h 1e300": (changed(k_h=1e300), True),
        "stroke negative": (changed(max_stroke_m=-0.04, knot_stroke_m=[0.0, -0.01, -0.02, -0.04]), True),
        "stroke NaN": (changed(max_stroke_m=float("nan")), True),
        "stroke in mm": (changed(max_stroke_m=40, knot_stroke_m=[0, 10, 20, 40]), True),
        "stroke 1e-300": (changed(max_stroke_m=1e-300, knot_stroke_m=[0, 2.5e-301, 5e-301, 1e-300]), True),
        "knots null": (changed(knot_stroke_m=None), True),
        "knots past the stroke": (changed(knot_stroke_m=[0.0, 0.01, 0.02, 0.08]), True),
        "knots not increasing": (changed(knot_stroke_m=[0.0, 0.02, 0.01, 0.04]), True),
        "areas increasing": (changed(area_m2=[1e-6, 2e-5, 3e-5, 4e-5]), True),
        "areas negative": (changed(area_m2=[4e-5, 3e-5, 2e-5, -1e-6]), True),
        "area 1 m^2": (changed(area_m2=[4.0, 3.0, 2.0, 1.0]), True),
        "areas ragged": (changed(area_m2=[[4e-5, 3e-5], [2e-5]]), True),
        "area and knot counts differ": (changed(area_m2=[4e-5, 3e-5, 2e-5]), True),
        "no k_h": (changed(k_h=...), True),
        "no areas": (changed(area_m2=...), True),
        "empty object": ("{}", True),
        "a list": ("[1, 2, 3]", True),
        "not JSON": ("k_h = 1", True),
        "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", True),
        "empty file": ("", True),
        "future format": (changed(format="helmetopt-design/99"), True),
        "unknown location": (changed(max_stroke_m={"ZZ": 0.04}), True),
        "bad region_index": (changed(region_index=[3]), True),
        "piston negative": (changed(piston_area_m2=-1.0), True),
    }


def toml_cases() -> dict:
    return {
        "syntax error": ("[design\nnum_knots = 8", True),
        "unknown section": ("[desing]\nnum_knots = 8\n", True),
        "unknown key": ("[design]\nnum_knot = 8\n", True),
        "string for a number": ('[design]\nnum_knots = "eight"\n', True),
        "NaN stroke": ("[design]\nmax_stroke_m = nan\n", True),
        "1e300 stroke": ("[design]\nmax_stroke_m = 1e300\n", True),
        "stroke in mm": ("[design]\nmin_stroke_m = 35\nmax_stroke_m = 40\n", True),
        "negative stroke": ("[design]\nmin_stroke_m = -0.04\n", True),
        "min above max stroke": ("[design]\nmin_stroke_m = 0.05\nmax_stroke_m = 0.04\n", True),
        "one knot": ("[design]\nnum_knots = 1\n", True),
        "negative iterations": ("[optimizer]\nadam_iterations = -5\n", True),
        "binary": (b"\x00\xff\xfe[design]\x00", True),
        "a table for a number": ("[design]\nnum_knots = {a = 1}\n", True),
        "boolean for a number": ("[design]\nnum_knots = true\n", True),
        "huge integer": ("[design]\nnum_knots = 99999999999999999999\n", True),
    }


def api_cases() -> dict:
    import jax.numpy as jnp

    from helmetopt.metrics.brain import brain_injury_criterion, bric_risk, damage
    from helmetopt.metrics.filters import butterworth_lowpass, cfc_filter
    from helmetopt.metrics.kinematics import head_injury_criterion, hic15, peak_resultant, resultant
    from helmetopt.models.head import THIM, RigidHead
    from helmetopt.models.pads.fluid import FluidDamper
    from helmetopt.models.pads.orifice import KnotOrifice
    from helmetopt.optimize.batches import DropBatch
    from helmetopt.scenarios.sampling import ImpactDistribution

    t = np.arange(200) * 1e-4
    a = 50 * np.sin(np.pi * t / t[-1])
    nan = float("nan")
    return {
        "RigidHead(-4.54)": lambda: RigidHead(-4.54),
        "RigidHead(nan)": lambda: RigidHead(nan),
        "RigidHead(inf)": lambda: RigidHead(float("inf")),
        "RigidHead(0)": lambda: RigidHead(0.0),
        "RigidHead(None)": lambda: RigidHead(None),
        "RigidHead('heavy')": lambda: RigidHead("heavy"),
        "RigidHead([4.5, 5])": lambda: RigidHead([4.5, 5.0]),
        "THIM.anterior_posterior(k1_N_m=-1)": lambda: THIM.anterior_posterior(k1_N_m=-1.0),
        "THIM.anterior_posterior(c1_N_s_m=nan)": lambda: THIM.anterior_posterior(c1_N_s_m=nan),
        "THIM.lateral(c2_N_s_m=0)": lambda: THIM.lateral(c2_N_s_m=0.0),
        "FluidDamper.constant_force(-4.5, 0.04)": lambda: FluidDamper.constant_force(-4.5, 0.04),
        "FluidDamper.constant_force(4.5, -0.04)": lambda: FluidDamper.constant_force(4.5, -0.04),
        "FluidDamper.constant_force(4.5, nan)": lambda: FluidDamper.constant_force(4.5, nan),
        "KnotOrifice.from_areas increasing": lambda: KnotOrifice.from_areas([0, 0.5, 1], [1e-6, 2e-5, 3e-5]),
        "KnotOrifice.from_areas NaN": lambda: KnotOrifice.from_areas([0, 1], [nan, 1e-6]),
        "KnotOrifice.from_areas zero": lambda: KnotOrifice.from_areas([0, 1], [1e-5, 0.0]),
        "KnotOrifice.from_areas shape mismatch": lambda: KnotOrifice.from_areas([0, 0.5, 1], [2e-5, 1e-5]),
        "KnotOrifice.from_areas empty": lambda: KnotOrifice.from_areas([], []),
        "hic15 all NaN": lambda: hic15(t, np.full_like(t, nan)),
        "hic15 one NaN": lambda: hic15(t, np.where(np.arange(t.size) == 50, nan, a)),
        "hic15 empty": lambda: hic15(np.array([]), np.array([])),
        "hic15 one sample": lambda: hic15(t[:1], a[:1]),
        "hic15 lengths differ": lambda: hic15(t, a[:-1]),
        "hic15 2-D accel": lambda: hic15(t, np.stack([a, a, a], axis=1)),
        "hic15 None": lambda: hic15(None, None),
        "hic15 time decreasing": lambda: hic15(t[::-1], a),
        "HIC window 0": lambda: head_injury_criterion(t, a, 0.0),
        "HIC window -0.015": lambda: head_injury_criterion(t, a, -0.015),
        "HIC window nan": lambda: head_injury_criterion(t, a, nan),
        "peak_resultant 1-D": lambda: peak_resultant(a),
        "peak_resultant empty": lambda: peak_resultant(np.zeros((0, 3))),
        "peak_resultant width 2": lambda: peak_resultant(np.ones((5, 2))),
        "resultant 1-D": lambda: resultant(a),
        "cfc_filter class 7": lambda: cfc_filter(a, 10_000.0, 7),
        "cfc_filter rate -1": lambda: cfc_filter(a, -1.0, 60),
        "cfc_filter rate nan": lambda: cfc_filter(a, nan, 60),
        "cfc_filter empty": lambda: cfc_filter(np.array([]), 10_000.0, 60),
        "cfc_filter None": lambda: cfc_filter(None, 10_000.0, 60),
        "butterworth cutoff above Nyquist": lambda: butterworth_lowpass(a, 10_000.0, 6_000.0),
        "butterworth odd order": lambda: butterworth_lowpass(a, 10_000.0, 100.0, order=3),
        "butterworth cutoff 0": lambda: butterworth_lowpass(a, 10_000.0, 0.0),
        "BrIC 1-D": lambda: brain_injury_criterion(a),
        "BrIC empty": lambda: brain_injury_criterion(np.zeros((0, 3))),
        "BrIC critical values negative": lambda: brain_injury_criterion(np.ones((5, 3)), (-1.0, 1.0, 1.0)),
        "bric_risk level AIS9": lambda: bric_risk(1.0, "AIS9"),
        "DAMAGE 1-D alpha": lambda: damage(t, a),
        "DAMAGE empty": lambda: damage(np.array([]), np.zeros((0, 3))),
        "DAMAGE lengths differ": lambda: damage(t, np.zeros((t.size - 1, 3))),
        "DropBatch speed -5": lambda: DropBatch(RigidHead(4.54), [-5.0]),
        "DropBatch speed nan": lambda: DropBatch(RigidHead(4.54), [nan]),
        "DropBatch no speeds": lambda: DropBatch(RigidHead(4.54), []),
        "ImpactDistribution median -1": lambda: ImpactDistribution(median_speed_m_s=-1.0),
        "ImpactDistribution min above max": lambda: ImpactDistribution(min_speed_m_s=12.0, max_speed_m_s=4.0),
        "ImpactDistribution sd nan": lambda: ImpactDistribution(log_speed_sd=nan),
        "ImpactDistribution weights negative": lambda: ImpactDistribution(location_weights=(-1.0,) * 8),
        "jnp input to RigidHead(-1)": lambda: RigidHead(jnp.asarray(-1.0)),
    }


def cases(work: Path, rng):
    """(group, name, kind, payload, refuse, keep) for every case; files made in ``work``."""
    (work / "valid.json").write_text(json.dumps(VALID_DESIGN))
    (work / "record.csv").write_text(HEADER + _record_rows())
    t = np.arange(300) * 1e-4
    (work / "drop.csv").write_text(
        "time_s,accel_m_s2,force_N\n"
        + "".join(f"{ti},{400 * np.sin(np.pi * ti / 0.01)},{1600 * np.sin(np.pi * ti / 0.01)}\n" for ti in t.tolist())
    )
    for name, (argv, accepted) in FLAG_CASES.items():
        for value in HOSTILE_NUMBERS:
            if value in accepted:
                continue  # a legitimate value (seed 0, zero optimiser steps): nothing to find
            yield "flags", f"{name} {value!r}", "cli", [a.replace("{}", value) for a in argv], value not in accepted, ()
    for index, (name, (content, refuse)) in enumerate(csv_cases(rng).items()):
        path = work / f"record{index}.csv"
        path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8", "surrogatepass"))
        yield "metrics CSV", name, "cli", ["metrics", "--csv", str(path), "--json"], refuse, (path,)
    for path, what in ((work / "nothing.csv", "missing"), (work, "a directory")):
        yield "metrics CSV", what, "cli", ["metrics", "--csv", str(path), "--json"], True, ()
        yield (
            "fit-pad CSV",
            what,
            "cli",
            ["fit-pad", str(path), "--pad", "foam", "--speed", "3", "--stroke", "0.02"],
            True,
            (),
        )
    for index, (name, (content, refuse)) in enumerate(design_cases().items()):
        path = work / f"design{index}.json"
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        output = work / f"design{index}.k"
        yield (
            "design JSON",
            f"export-lsdyna: {name}",
            "cli",
            ["export-lsdyna", str(path), "-o", str(output)],
            refuse,
            (path,),
        )
        if refuse:  # the accepted one would compute the matrix in every command: once is enough
            for command in (
                ["evaluate", "--helmet", "liquid", "--design"],
                ["sweep", "--samples", "8", "--chunk", "8", "--design"],
                ["drop", "--speed", "5", "--design"],
                ["compare"],
                ["optimize", "--iterations", "1", "--init"],
            ):
                argv = [
                    *command,
                    str(path),
                    *(["--out", str(work / "o")] if command[0] in ("sweep", "optimize") else []),
                ]
                yield "design JSON", f"{command[0]}: {name}", "cli", argv, True, (path,)
    for path, what in ((work / "nothing.json", "missing"), (work, "a directory")):
        yield (
            "design JSON",
            f"evaluate: {what}",
            "cli",
            ["evaluate", "--helmet", "liquid", "--design", str(path)],
            True,
            (),
        )
        yield (
            "design JSON",
            f"export-lsdyna: {what}",
            "cli",
            ["export-lsdyna", str(path), "-o", str(work / "x.k")],
            True,
            (),
        )
    for index, (name, (content, refuse)) in enumerate(toml_cases().items()):
        path = work / f"config{index}.toml"
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        yield (
            "TOML config",
            name,
            "cli",
            ["optimize", "--config", str(path), "--out", str(work / "opt"), "--json"],
            refuse,
            (path,),
        )
    for path, what in ((work / "nothing.toml", "missing"), (work, "a directory")):
        yield "TOML config", what, "cli", ["optimize", "--config", str(path), "--out", str(work / "opt")], True, ()
    yield from output_cases(work)
    yield from result_cases(work)
    yield from schema_cases(work)
    for name, call in api_cases().items():
        # NaN in, NaN out is HIC's contract (a failed simulation gives a NaN, never a 0).
        yield "API", name, "api", call, "nan" if "NaN" in name and name.startswith("hic15") else True, ()
    # Random junk as flags: whatever words, never a traceback.
    words = [
        "--speed",
        "--stroke",
        "--json",
        "--out",
        "5",
        "-1",
        "nan",
        "drop",
        "sweep",
        "x",
        "--",
        "-",
        "=",
        "\x00",
        "é",
    ]
    for k in range(40):
        argv = [str(w) for w in rng.choice(words, size=int(rng.integers(1, 6)))]
        yield "random argv", " ".join(argv), "cli", argv, None, ()  # exit 0 or a clean refusal are both fine


def output_cases(work: Path):
    """Output paths: the input itself, an existing file, a folder in use, impossible paths."""
    existing = work / "existing.k"
    existing.write_text("keep me\n")
    design = work / "valid.json"
    a_file = work / "a_file"
    a_file.write_text("keep me too\n")
    held = work / "held"
    held.mkdir(exist_ok=True)
    (held / "design.json").write_text(json.dumps(VALID_DESIGN))
    (held / "sweep_summary.json").write_text("{}")
    yield (
        "output paths",
        "export onto its input",
        "cli",
        ["export-lsdyna", str(design), "-o", str(design)],
        True,
        (design,),
    )
    yield (
        "output paths",
        "export onto an existing file",
        "cli",
        ["export-lsdyna", str(design), "-o", str(existing)],
        True,
        (existing,),
    )
    yield (
        "output paths",
        "export into a missing folder",
        "cli",
        ["export-lsdyna", str(design), "-o", str(work / "no" / "x.k")],
        True,
        (),
    )
    yield "output paths", "export onto a folder", "cli", ["export-lsdyna", str(design), "-o", str(held)], True, (held,)
    if Path("/dev/full").exists():
        yield (
            "output paths",
            "export onto a full device",
            "cli",
            ["export-lsdyna", str(design), "-o", "/dev/full", "--force"],
            True,
            (),
        )
    for command in (
        ["sweep", "--samples", "8", "--chunk", "8"],
        ["optimize", "--iterations", "1"],
        ["pareto", "--iterations", "1"],
    ):
        name = command[0]
        yield "output paths", f"{name} --out a file", "cli", [*command, "--out", str(a_file)], True, (a_file,)
        yield "output paths", f"{name} --out /dev/null", "cli", [*command, "--out", "/dev/null"], True, ()
        yield "output paths", f"{name} --out a folder in use", "cli", [*command, "--out", str(held)], True, (held,)
        yield (
            "output paths",
            f"{name} --out under a file",
            "cli",
            [*command, "--out", str(a_file / "x")],
            True,
            (a_file,),
        )
    fit = [
        "fit-pad",
        str(work / "drop.csv"),
        "--pad",
        "foam",
        "--speed",
        "3",
        "--stroke",
        "0.02",
        "--adam-steps",
        "2",
        "--lbfgs-steps",
        "2",
    ]
    yield "output paths", "fit-pad --out a file", "cli", [*fit, "--out", str(a_file)], True, (a_file,)
    yield "output paths", "neck --plot a folder", "cli", ["neck-certification", "--plot", str(held)], True, (held,)
    yield (
        "output paths",
        "neck --plot in a missing folder",
        "cli",
        ["neck-certification", "--plot", str(work / "no" / "n.png")],
        True,
        (),
    )
    yield (
        "output paths",
        "metrics --csv onto nothing, --json",
        "cli",
        ["metrics", "--csv", str(work / "record.csv"), "--json"],
        False,
        (work / "record.csv",),
    )


# --- results, mixed outputs and faults (issue 28 items 2, 5, 6) ---------------------------

SMALL_DROP_CONFIG = """[scenario]
kind = "drop"
num_samples = 256
[objective]
terms = {peak_force = 1.0, stroke = 0.1}
[optimizer]
adam_iterations = ITERATIONS
log_every = 1
checkpoint_every = 1
[output]
plots = false
"""
"""A small drop problem (256 samples, the default damper); ITERATIONS is set per case."""


def result_cases(work: Path):
    """Tolerances no solver resolves an impact with: refused before anything is simulated
    (issue 28: ``atol = 1e10`` reported HIC15 3.9e23 and a 0.198 m stroke on a 0.04 m damper)."""
    for key, value in (("atol", "1e10"), ("atol", "1e-3"), ("rtol", "1e300"), ("rtol", "1e-16"), ("rtol", "0.5")):
        path = work / f"tolerance_{key}_{value}.toml"
        path.write_text(
            SMALL_DROP_CONFIG.replace("ITERATIONS", "1").replace("num_samples", f"{key} = {value}\nnum_samples")
        )
        argv = ["optimize", "--config", str(path), "--out", str(work / f"tol-{key}-{value}"), "--json"]
        yield "absurd results", f"[scenario] {key} = {value}", "cli", argv, True, (path,)


AS_FROM_A_TERMINAL = (
    "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "sys.argv[0] = 'helmetopt'; runpy.run_module('helmetopt', run_name='__main__')"
)
"""``python -m helmetopt`` with SIGINT handled as Python does when started from a terminal:
a campaign started in the background (``&`` in a script) hands its children SIGINT
ignored, and a ``preexec_fn`` would fork a process that has JAX's threads."""


def _helmetopt(argv, work: Path, cache: Path, timeout_s: float = 600, signal_at=None):
    """``helmetopt argv`` in a subprocess (its own process: a signal reaches it as from a
    terminal), with the campaign's compilation cache. ``signal_at``: (seconds, a word
    stderr must show first, or a file that must exist first; the signal) to send. Returns (exit code, stderr)."""
    import subprocess
    import sys

    env = {**os.environ, "HELMETOPT_CACHE_DIR": str(cache), "HELMETOPT_NO_CACHE": "0", "JAX_PLATFORMS": "cpu"}
    process = subprocess.Popen(
        [sys.executable, "-c", AS_FROM_A_TERMINAL, *argv],
        cwd=work,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    err = ""
    if signal_at is not None:
        when, sig = signal_at
        if isinstance(when, str):
            while when not in err and process.poll() is None:
                err += process.stderr.readline()
        elif isinstance(when, Path):
            while not when.exists() and process.poll() is None:
                time.sleep(0.05)
        else:
            time.sleep(when)
        process.send_signal(sig)
    try:
        rest = process.communicate(timeout=timeout_s)[1]
    except Exception:  # noqa: BLE001  (a run that does not end is what is looked for)
        process.kill()
        rest = process.communicate()[1]
        return "over budget", err + rest
    return process.returncode, err + rest


def _fault_outcome(code, err: str, expected: int, extra_lines: int = 0) -> tuple[str, str]:
    """The outcome of a run that must end with exit ``expected``, one error line (at most
    ``extra_lines`` other lines of notice besides the progress), no traceback."""
    lines = [line for line in err.strip().splitlines() if line.strip()]
    last = lines[-1] if lines else ""
    if "Traceback (most recent call last)" in err:
        return "traceback", last[:300]
    if code == 0 and expected != 0:
        return "silently wrong answer", f"exit 0; {last[:200]}"
    if code != expected:
        return "messy refusal", f"exit {code}, expected {expected}: {last[:250]}"
    if "UserWarning" in err or sum(line.startswith("helmetopt: ") for line in lines) > 1 + extra_lines:
        return "messy refusal", f"exit {code}: more than one line: {err.strip()[-300:]}"
    return "ok", f"exit {code}: {last[:200]}"


def _row(group: str, case: str, outcome: str, detail: str, begun: float) -> dict:
    return {"group": group, "case": case, "outcome": outcome, "detail": detail, "seconds": time.perf_counter() - begun}


def fault_cases(work: Path) -> Iterator[dict]:
    """Ctrl-C at every moment of ``optimize``, SIGKILL during a checkpoint write, broken
    cache entries and stale temporary files: each run in a subprocess."""
    import signal as signals

    cache = work / "fault-cache"
    config = work / "fault.toml"
    config.write_text(SMALL_DROP_CONFIG.replace("ITERATIONS", "400"))
    begun = time.perf_counter()
    warm = _helmetopt(["drop", "--speed", "5", "--stroke", "0.04"], work, cache)  # fills the cache
    yield _row("faults", "a drop with an empty cache", *_fault_outcome(*warm, 0), begun)
    for delay in (0.3, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 13.0, 20.0, "adam iter"):
        begun = time.perf_counter()
        out = work / f"sigint-{delay}"
        code, err = _helmetopt(
            ["optimize", "--config", str(config), "--out", str(out)], work, cache, signal_at=(delay, signals.SIGINT)
        )
        outcome, detail = _fault_outcome(code, err, 130)
        if outcome == "ok" and out.exists():
            record = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
            if record.get("status") != "interrupted":
                outcome, detail = "silently wrong answer", f"run.json says {record.get('status')!r}"
            elif any(out.glob(".*.tmp*")):
                outcome, detail = "data lost", f"temporary files left: {[p.name for p in out.glob('.*.tmp*')]}"
        yield _row(
            "faults",
            f"optimize, SIGINT at {delay if isinstance(delay, str) else f'{delay:g} s'}",
            outcome,
            detail,
            begun,
        )
    # The run interrupted in its iterations resumes from its checkpoint (with fewer iterations: it stops at once).
    begun = time.perf_counter()
    out = work / "sigint-adam iter"
    short = work / "fault_short.toml"
    short.write_text(SMALL_DROP_CONFIG.replace("ITERATIONS", "400"))
    code, err = _helmetopt(["optimize", "--config", str(short), "--out", str(out), "--iterations", "3"], work, cache)
    outcome, detail = _fault_outcome(code, err, 0)
    if outcome == "ok" and "resumed from" not in err:
        outcome, detail = "data lost", "the re-run did not resume from the checkpoint"
    yield _row("faults", "optimize, resumed after SIGINT", outcome, detail, begun)
    yield from kill_cases(work, cache, config)
    # Broken cache entries: zero bytes (a full disk), random bytes, a truncated program, a stale program temporary.
    begun = time.perf_counter()
    entries = sorted(cache.glob("*-cache"))
    for i, entry in enumerate(entries):
        entry.write_bytes(b"" if i % 2 else os.urandom(64))
        os.utime(entry, (1.0e9, 1.0e9))
    for program in (cache / "helmetopt-programs").glob("*.jaxexport"):
        program.write_bytes(program.read_bytes()[:100])
    stale = cache / "helmetopt-programs" / ".drop-0.jaxexport.abcd1234.tmp"
    stale.write_bytes(b"junk")
    os.utime(stale, (1.0e9, 1.0e9))
    code, err = _helmetopt(["drop", "--speed", "5", "--stroke", "0.04"], work, cache)
    outcome, detail = _fault_outcome(code, err, 0, extra_lines=1)
    if outcome == "ok" and stale.exists():
        outcome, detail = "data lost", "the program store's stale temporary file is still there"
    yield _row(
        "faults", f"drop with {len(entries)} broken cache entries and a truncated program", outcome, detail, begun
    )
    begun = time.perf_counter()
    code, err = _helmetopt(["drop", "--speed", "5", "--stroke", "0.04"], work, cache)
    outcome, detail = _fault_outcome(code, err, 0)
    if outcome == "ok" and "helmetopt: " in err:
        outcome, detail = "messy refusal", f"the repaired cache still costs a line: {err.strip()[-200:]}"
    yield _row("faults", "drop again: the cache was repaired", outcome, detail, begun)


def early_sigint_cases(work: Path) -> Iterator[dict]:
    """Ctrl-C in the first moments of ``python -m helmetopt drop``, measured from the
    package's import (``-X importtime``'s line for it): before that line the process is
    Python's own start-up. SIGINT at its default disposition whatever the campaign's
    (``posix_spawn``'s ``setsigdef``, the real ``-m`` entry rather than a wrapper)."""
    import signal as signals

    for delay_s in (0.0, 0.005, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0):
        begun, delay = time.perf_counter(), delay_s
        read, write = os.pipe()
        command = [sys.executable, "-X", "importtime", "-m", "helmetopt", "drop", "--speed", "5", "--stroke", "0.04"]
        env = {**os.environ, "HELMETOPT_NO_CACHE": "1", "JAX_PLATFORMS": "cpu"}
        devnull = (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0)
        pid = os.posix_spawn(
            sys.executable, command, env, file_actions=[(os.POSIX_SPAWN_DUP2, write, 2), devnull],
            setsigdef=(signals.SIGINT,),
        )  # fmt: skip
        os.close(write)
        err, imported = b"", None
        with os.fdopen(read, "rb", buffering=0) as stream:
            os.set_blocking(read, False)
            while True:
                try:
                    chunk = stream.read(65536)
                except BlockingIOError:
                    chunk = None
                if chunk == b"":
                    break
                err += chunk or b""
                if imported is None and b"| helmetopt\n" in err:
                    imported = time.perf_counter()
                if imported is not None and delay is not None and time.perf_counter() >= imported + delay:
                    os.kill(pid, signals.SIGINT)
                    delay = None
                time.sleep(0.001)
        code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
        text = "\n".join(line for line in err.decode().splitlines() if not line.startswith("import time:"))
        case = f"drop, SIGINT {delay_s:g} s after the package's import"
        yield _row("faults", case, *_fault_outcome(code, text, 130), begun)


def unconverged_cases(work: Path) -> Iterator[dict]:
    """A fixed-step solve whose Newton iterations stop short (one iteration at 4x the
    default step on a 9.3 m/s stop, peaks 1 % off): the commands' result gate refuses it
    (exit 3, one line), where it used to report the numbers. No command takes a solver's
    iteration count, so the solve is the library's and the gate the commands' own."""
    import equinox as eqx

    import helmetopt as ho
    from helmetopt.cli._common import refuse_invalid
    from helmetopt.scenarios import drop_peaks_fixed_step
    from helmetopt.solvers import ExponentialDIRKSolver

    head = ho.THIM.lateral()
    drop = ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))
    for iterations, expected in ((1, 3), (8, 0)):
        begun = time.perf_counter()
        solver = ExponentialDIRKSolver(2.0e-4, 175, 1, newton_iterations=iterations)
        peaks = eqx.filter_jit(drop_peaks_fixed_step)(drop, 9.3, solver)
        err, code = io.StringIO(), 0
        with contextlib.redirect_stderr(err):
            try:
                energy_J = 0.5 * head.total_mass_kg * 9.3**2
                refuse_invalid(vars(peaks), ["9.3 m/s"], "the drop", max_stroke_m=0.04, impact_energy_J=energy_J)
            except SystemExit as stop:
                code = stop.code
        case = f"a drop solved with {iterations} Newton iteration(s) at 200 us"
        yield _row("absurd results", case, *_fault_outcome(code, err.getvalue(), expected), begun)


def kill_cases(work: Path, cache: Path, config: Path) -> Iterator[dict]:
    """SIGKILL once a checkpoint is on disk (no handler runs), then the temporary file of
    a checkpoint write planted: the next run removes it and resumes."""
    import signal as signals

    # SIGKILL during the iterations (no handler runs), with the temporary file of a checkpoint write planted.
    begun = time.perf_counter()
    out = work / "sigkill"
    _helmetopt(
        ["optimize", "--config", str(config), "--out", str(out)],
        work,
        cache,
        signal_at=(out / "checkpoint.npz", signals.SIGKILL),
    )
    (out / ".checkpoint.0123abcd.tmp.npz").write_bytes(b"half a checkpoint")
    # 20: past where the killed run's checkpoint is (a few iterations), so the re-run resumes it.
    code, err = _helmetopt(["optimize", "--config", str(config), "--out", str(out), "--iterations", "20"], work, cache)
    outcome, detail = _fault_outcome(code, err, 0, extra_lines=2)  # "taking over", "removed 1 temporary file"
    if outcome == "ok" and (any(out.glob(".*.tmp*")) or "resumed from" not in err):
        outcome, detail = "data lost", f"left {[p.name for p in out.glob('.*.tmp*')]}; resumed: {'resumed' in err}"
    yield _row("faults", "optimize after SIGKILL, a checkpoint temporary left", outcome, detail, begun)


def mixed_output_cases(work: Path) -> Iterator[dict]:
    """A feasible run, then an infeasible re-run (exit 4) into the same folder: nothing of
    the first may sit beside the second's files unmarked, and a reader of the folder's
    designs is told (issue 28: the old design.json stayed beside design_infeasible.json)."""
    cache = work / "fault-cache"
    out = work / "mixed"
    feasible, infeasible = work / "feasible.toml", work / "infeasible.toml"
    feasible.write_text(SMALL_DROP_CONFIG.replace("ITERATIONS", "2"))
    # 1 % above the least any damper needs (m v^2 / (2 D) = 4908 N, the THIM A-P head at 9.3 m/s
    # on 40 mm): accepted, and out of reach in 2 iterations (tests/test_constraints.py's ceiling).
    infeasible.write_text(SMALL_DROP_CONFIG.replace("ITERATIONS", "2") + "[constraints]\npeak_force_max_N = 4960.0\n")
    begun = time.perf_counter()
    code, err = _helmetopt(["optimize", "--config", str(feasible), "--out", str(out)], work, cache)
    yield _row("mixed outputs", "a feasible run", *_fault_outcome(code, err, 0), begun)
    begun = time.perf_counter()
    code, err = _helmetopt(["optimize", "--config", str(infeasible), "--out", str(out), "--no-resume"], work, cache)
    outcome, detail = _fault_outcome(code, err, 4)
    record = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    left = [name for name in ("design.json", "orifice_schedule.csv") if (out / name).exists()]
    if outcome == "ok" and (left or record.get("status") != "infeasible"):
        outcome, detail = "silently wrong answer", f"beside the infeasible run's files: {left}; run.json: {record}"
    if outcome == "ok" and not (out / "previous" / "design.json").exists():
        outcome, detail = "data lost", "the feasible run's design.json is gone, not in previous/"
    yield _row("mixed outputs", "an infeasible re-run into the same folder", outcome, detail, begun)
    for name, expected, lines in (
        ("design_infeasible.json", 0, 1),  # this run's, from a run that did not succeed: one warning
        ("previous/design.json", 0, 0),  # the feasible run's, its record beside it
    ):
        begun = time.perf_counter()
        deck = work / f"mixed-{name.replace('/', '-')}.k"
        code, err = _helmetopt(["export-lsdyna", str(out / name), "-o", str(deck), "--force"], work, cache)
        outcome, detail = _fault_outcome(code, err, expected, extra_lines=lines)
        if outcome == "ok" and ("warning" in err) != bool(lines):
            outcome, detail = "silently wrong answer", f"warning expected: {bool(lines)}; stderr: {err.strip()[-200:]}"
        yield _row("mixed outputs", f"export-lsdyna {name}", outcome, detail, begun)
    begun = time.perf_counter()
    if not (out / "previous" / "design.json").exists():
        return
    (out / "design.json").write_bytes((out / "previous" / "design.json").read_bytes())  # copied back by hand
    code, err = _helmetopt(
        ["export-lsdyna", str(out / "design.json"), "-o", str(work / "mixed.k"), "--force"], work, cache
    )
    yield _row(
        "mixed outputs",
        "export-lsdyna of a design the folder's last run did not write",
        *_fault_outcome(code, err, 2),
        begun,
    )


# --- issue 28: one schema per input file ----------------------------------------------------
# Each generator is a class of the issue: the structure of a file, the range of every field of
# every schema (walked from the schemas themselves), contradictory fields, runs that can do
# nothing, and text that would reach another format. Every case must be refused (exit 2, one line).


def _matrix_text() -> str:
    from helmetopt.data_files import builtin_text

    return builtin_text("nfl_test_matrix.toml")


def _config_argv(path: Path, work: Path) -> list[str]:
    return ["optimize", "--config", str(path), "--iterations", "0", "--out", str(work / "opt28"), "--json"]


def structure_cases(work: Path):
    """Files whose shape, not their values, is hostile."""
    deep_json, long_int = "[" * 100_000 + "]" * 100_000, "1" * 5001
    designs = {
        "config.design null": json.dumps({**VALID_DESIGN, "config": {"design": None}}),
        "config.design a list": json.dumps({**VALID_DESIGN, "config": {"design": [0.03, 0.04]}}),
        "config.design a string": json.dumps({**VALID_DESIGN, "config": {"design": "x"}}),
        "nested 100,000 deep": deep_json,
        "a key nested 100,000 deep": json.dumps(VALID_DESIGN)[:-1] + ', "x": ' + deep_json + "}",
        "a 5,001-digit integer": json.dumps(VALID_DESIGN)[:-1] + ', "k_h": ' + long_int + "}",
        "a 5,001-digit metadata integer": json.dumps(VALID_DESIGN)[:-1] + ', "iterations": ' + long_int + "}",
    }
    for name, text in designs.items():
        path = work / f"s28_{len(name)}_{abs(hash(name)) % 10**6}.json"
        path.write_text(text)
        for command in (
            ["export-lsdyna", str(path), "-o", str(work / "s28.k")],
            ["drop", "--speed", "5", "--design", str(path)],
        ):
            yield "structure", f"{command[0]}: design {name}", "cli", command, True, (path,)
    for command in (
        ["export-lsdyna", "/dev/zero", "-o", str(work / "s28.k")],
        ["drop", "--speed", "5", "--design", "/dev/zero"],
    ):
        yield "structure", f"{command[0]}: design /dev/zero", "cli", command, True, ()
    configs = {
        "arrays nested 3,000 deep": "[design]\ntrain = " + "[" * 3000 + "]" * 3000 + "\n",
        "inline tables nested 3,000 deep": "[objective]\nterms = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
        "a 5,001-digit integer": f"[design]\nnum_knots = {long_int}\n",
        "init = /dev/zero": '[design]\ninit = "/dev/zero"\n',
        "init = a folder": f'[design]\ninit = "{work}"\n',
        "matrix = /dev/zero": '[scenario]\nmatrix = "/dev/zero"\n',
        "a section that is a value": "design = 3\n",
        "an array of tables for a section": "[[design]]\nnum_knots = 8\n",
    }
    for index, (name, text) in enumerate(configs.items()):
        path = work / f"s28_config{index}.toml"
        path.write_text(text)
        yield "structure", f"config {name}", "cli", _config_argv(path, work), True, (path,)
    matrices = {
        "arrays nested 3,000 deep": "speeds_m_s = " + "[" * 3000 + "]" * 3000 + "\n",
        "a 5,001-digit speed": f"speeds_m_s = [{long_int}]\n",
        "location a number": "location = 3\n" + _matrix_text().split("[[location]]")[0],
    }
    for index, (name, text) in enumerate(matrices.items()):
        path = work / f"s28_matrix{index}.toml"
        path.write_text(text)
        argv = ["evaluate", "--helmet", "foam", "--matrix", str(path), "--json"]
        yield "structure", f"matrix {name}", "cli", argv, True, (path,)
    yield "structure", "metrics CSV /dev/zero", "cli", ["metrics", "--csv", "/dev/zero"], True, ()
    yield "structure", "matrix /dev/zero", "cli", ["evaluate", "--helmet", "foam", "--matrix", "/dev/zero"], True, ()


def _hostile(field):
    """(label, value) below, above and of the wrong type for a schema field."""
    if field.kind == "any":
        return
    yield "wrong type", 1.5 if field.kind in ("str", "identifier") else "x"
    bound = field.bound
    if bound is None:
        return
    integer = field.kind == "int"
    below = bound.low if bound.low_open else (bound.low - 1 if integer else bound.low - max(abs(bound.low), 1e-30) / 2)
    above = bound.high + 1 if integer else bound.high * 2 + 1
    for label, value in (("below", below), ("above", above)):
        if bound.off is None or value != bound.off:
            yield label, value


def _placed(field, value):
    if field.kind == "table" and not isinstance(value, str):
        return {field.choices[0] if field.choices else "x": value}
    if field.many is not None:
        return [value] * max(field.many[0], 1)
    return value


def _toml_value(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def range_cases(work: Path):
    """Every field of the configuration, matrix and design schemas, below, above and of
    the wrong type, through the command that reads the file."""
    import tomllib

    from helmetopt.io.config_schema import CONFIG_SCHEMA
    from helmetopt.io.design import DESIGN_SCHEMA
    from helmetopt.scenarios.matrix_schema import MATRIX_SCHEMA

    for section in CONFIG_SCHEMA.tables:
        # A table of named tables ([scenarios.<name>]) is walked through one named "x".
        header = f"[{section.name}.x]" if section.each is not None else f"[{section.name}]"
        for field in (section.each or section).fields:
            for label, value in _hostile(field):
                path = work / f"r28_{section.name}_{field.name}_{label.replace(' ', '_')}.toml"
                path.write_text(f"{header}\n{field.name} = {_toml_value(_placed(field, value))}\n")
                yield (
                    "ranges",
                    f"config [{section.name}] {field.name} {label}",
                    "cli",
                    _config_argv(path, work),
                    True,
                    (path,),
                )
    matrix = tomllib.loads(_matrix_text())

    def matrix_fields(table, path=()):
        for field in table.fields:
            yield path, field
        for sub in table.tables:
            yield from matrix_fields(sub, (*path, sub.name))

    for path, field in matrix_fields(MATRIX_SCHEMA):
        for label, value in _hostile(field):
            data = json.loads(json.dumps(matrix))
            target = data
            for name in path:
                target = target[name][0] if isinstance(target[name], list) else target[name]
            target[field.name] = _placed(field, value)
            file = work / f"r28_matrix_{'_'.join(path)}_{field.name}_{label.replace(' ', '_')}.toml"
            file.write_text(_toml_document(data))
            argv = ["evaluate", "--helmet", "foam", "--matrix", str(file), "--json"]
            yield "ranges", f"matrix {' '.join(path)} {field.name} {label}", "cli", argv, True, (file,)
    for field in DESIGN_SCHEMA.fields:
        for label, value in _hostile(field):
            record = dict(VALID_DESIGN)
            placed = _placed(field, value)
            record[field.name] = [placed, placed] if field.name in ("knot_stroke_m", "area_m2") else placed
            file = work / f"r28_design_{field.name}_{label.replace(' ', '_')}.json"
            file.write_text(json.dumps(record))
            argv = ["export-lsdyna", str(file), "-o", str(work / "r28.k"), "--force"]
            yield "ranges", f"design {field.name} {label}", "cli", argv, True, (file,)
    record = work / "r28_record.csv"
    record.write_text(HEADER + _record_rows(step_s=1e-12))
    yield (
        "ranges",
        "metrics CSV sampled every 1e-12 s",
        "cli",
        ["metrics", "--csv", str(record), "--json"],
        True,
        (record,),
    )
    record = work / "r28_record_slow.csv"
    record.write_text(HEADER + _record_rows(step_s=0.01))
    yield (
        "ranges",
        "metrics CSV sampled every 10 ms",
        "cli",
        ["metrics", "--csv", str(record), "--json"],
        True,
        (record,),
    )


def _toml_document(data: dict) -> str:
    """A TOML text of a test matrix's tables: plain keys, then tables, then arrays of tables."""

    def tables(value):
        return isinstance(value, list) and bool(value) and isinstance(value[0], dict)

    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict) and not tables(v)]
    for key, value in data.items():
        for item in [value] if isinstance(value, dict) else value if tables(value) else []:
            lines.append(f"[[{key}]]" if tables(value) else f"[{key}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def contradiction_cases(work: Path):
    """Two fields that cannot both hold."""
    designs = {
        "stroke_bounds_m [0.039, 1e308] vs max_stroke_m 0.04": {**VALID_DESIGN, "stroke_bounds_m": [0.039, 1e308]},
        "stroke_bounds_m [0.041, 0.05] vs max_stroke_m 0.04": {**VALID_DESIGN, "stroke_bounds_m": [0.041, 0.05]},
        "stroke_bounds_m reversed": {**VALID_DESIGN, "stroke_bounds_m": [0.05, 0.03]},
        "stroke_bounds_m vs config echo": {
            **VALID_DESIGN,
            "stroke_bounds_m": [0.03, 0.045],
            "config": {"design": {"min_stroke_m": 0.035, "max_stroke_m": 0.04}},
        },
        "config echo excludes the stroke": {
            **VALID_DESIGN,
            "config": {"design": {"min_stroke_m": 0.05, "max_stroke_m": 0.06}},
        },
        "a shared region with two k_h": {
            **VALID_DESIGN,
            "location_names": ["a", "b"],
            "max_stroke_m": 0.04,
            "k_h": [1.7e-6, 2e-6],
            "region_index": [0, 0],
        },
        "knots past max_stroke_m": {**VALID_DESIGN, "knot_stroke_m": [0.0, 0.01, 0.02, 0.05]},
    }
    for index, (name, record) in enumerate(designs.items()):
        path = work / f"c28_design{index}.json"
        path.write_text(json.dumps(record))
        for argv in (
            ["export-lsdyna", str(path), "-o", str(work / "c28.k"), "--force"],
            ["drop", "--speed", "5", "--design", str(path), "--json"],
        ):
            yield "contradictions", f"{argv[0]}: {name}", "cli", argv, True, (path,)
    configs = {
        "min_stroke_m above max_stroke_m": "[design]\nmin_stroke_m = 0.05\nmax_stroke_m = 0.04\n",
        "initial_stroke_m outside the bounds": "[design]\ninitial_stroke_m = 0.06\n",
        "robust min_speed above max_speed": "[robust]\nmin_speed_m_s = 9.0\nmax_speed_m_s = 4.0\n",
        "validation_seed equals seed": "[robust]\nsamples = 8\nseed = 3\nvalidation_seed = 3\n",
        "drop keys on the matrix scenario": '[scenario]\nkind = "matrix"\nspeeds_m_s = [5.0]\n',
        "rigid mass on a THIM head": '[scenario]\nkind = "drop"\nhead = "thim-ap"\nrigid_mass_kg = 5.0\n',
        "a named scenario's min_speed above its max_speed": '[scenarios.x]\nkind = "random_impacts"\n'
        "min_speed_m_s = 9.0\nmax_speed_m_s = 4.0\n",
        "a term of an undefined scenario": '[objective]\nterms = {"nowhere.hic15" = 1.0}\n',
        "exposure weights of the wrong length": '[objective]\naggregate = "exposure"\nspeed_weights = [1.0]\n'
        '[scenario]\nkind = "drop"\n',
    }
    for index, (name, text) in enumerate(configs.items()):
        path = work / f"c28_config{index}.toml"
        path.write_text(text)
        yield "contradictions", f"config {name}", "cli", _config_argv(path, work), True, (path,)
    path = work / "c28_matrix.toml"
    path.write_text(_matrix_text().replace('name = "AP"', 'name = "A"'))
    argv = ["evaluate", "--helmet", "foam", "--matrix", str(path), "--json"]
    yield "contradictions", "matrix with a repeated location name", "cli", argv, True, (path,)


def no_op_cases(work: Path):
    """Runs that cannot change anything."""
    configs = {
        "terms = {hic15 = 0.0}": "[objective]\nterms = {hic15 = 0.0}\n",
        "every default term weighted 0": "[objective]\nterms = {expected_concussions = 0.0, damage = 0.0, "
        "combined_metric = 0.0, hic15 = 0.0}\n",
        "train = []": "[design]\ntrain = []\n",
        "only a fixed stroke trained": '[design]\ntrain = ["stroke"]\nmin_stroke_m = 0.04\nmax_stroke_m = 0.04\n',
        "exposure location weights all 0": '[objective]\naggregate = "exposure"\n'
        f"location_weights = {[0.0] * 8}\nspeed_weights = [1.0, 1.0, 1.0]\n",
        "empty terms": "[objective]\nterms = {}\n",
    }
    for index, (name, text) in enumerate(configs.items()):
        path = work / f"n28_config{index}.toml"
        path.write_text(text)
        yield "no-op runs", f"optimize {name}", "cli", _config_argv(path, work), True, (path,)
        if index < 3:
            argv = ["pareto", "--config", str(path), "--iterations", "1", "--out", str(work / "par28")]
            yield "no-op runs", f"pareto {name}", "cli", argv, True, (path,)


def injection_cases(work: Path):
    """Names that would carry text into a keyword deck, a CSV or a path."""
    names = {
        "newline and *INCLUDE": "A\n*INCLUDE\nevil.k",
        "a keyword at the start": "*END",
        "a comma": "A,B",
        "a quote": 'A"B',
        "a path": "../../x",
        "a space": "left side",
        "a dollar (comment)": "$x",
        "non-ASCII": "Stirné",
        "empty": "",
    }
    for index, (label, name) in enumerate(names.items()):
        design = work / f"i28_design{index}.json"
        design.write_text(json.dumps({**VALID_DESIGN, "location_names": [name]}))
        for argv in (
            ["export-lsdyna", str(design), "-o", str(work / f"i28_{index}.k"), "--force"],
            ["export-lsdyna", str(design), "--drop", "5", "-o", str(work / f"i28d_{index}.k"), "--force"],
        ):
            yield (
                "text injection",
                f"design name {label}: {' '.join(argv[:1] + argv[2:3])}",
                "cli",
                argv,
                True,
                (design,),
            )
        matrix = work / f"i28_matrix{index}.toml"
        matrix.write_text(_matrix_text().replace('name = "A"', f"name = {json.dumps(name)}", 1))
        argv = ["evaluate", "--helmet", "foam", "--matrix", str(matrix), "--json"]
        yield "text injection", f"matrix name {label}", "cli", argv, True, (matrix,)


def schema_cases(work: Path):
    """Every class of issue 28 that a schema answers."""
    for generator in (structure_cases, range_cases, contradiction_cases, no_op_cases, injection_cases):
        yield from generator(work)


def run(groups: set[str] | None = None) -> dict:
    rng = np.random.default_rng(18)
    signal.signal(signal.SIGALRM, _alarm)
    results = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="helmetopt-fuzz-") as folder:
        work = Path(folder)
        old = Path.cwd()
        os.chdir(work)
        try:
            from helmetopt.cli._lock import hold_output_folder

            with hold_output_folder(work / "held"):  # the "folder in use" of output_cases
                for group, name, kind, payload, refuse, keep in cases(work, rng):
                    if groups is not None and group not in groups:
                        continue
                    begun = time.perf_counter()
                    if kind == "api":
                        outcome, detail = run_api(payload, refuse)
                    else:
                        outcome, detail = run_cli(payload, bool(refuse), keep)
                        if refuse is None and outcome in ("silently wrong answer", "refused a valid input"):
                            outcome = "ok"  # random words: exit 0 or one clean line are both right
                    results.append(
                        {
                            "group": group,
                            "case": name,
                            "outcome": outcome,
                            "detail": detail.replace(folder, "<tmp>"),
                            "seconds": round(time.perf_counter() - begun, 2),
                        }
                    )
                    if outcome != "ok":
                        print(f"{outcome:>22} | {group} | {name} | {detail.replace(folder, '<tmp>')[:160]}", flush=True)
            # Subprocess runs, minutes (FUZZ_FAULTS=0 skips them).
            if os.environ.get("FUZZ_FAULTS", "1") != "0" and (groups is None or groups & FAULT_GROUPS):
                generators = (fault_cases, mixed_output_cases) if "--new-faults" not in sys.argv[1:] else ()
                generators += (early_sigint_cases, unconverged_cases)
                for row in itertools.chain.from_iterable(generator(work) for generator in generators):
                    row["detail"] = row["detail"].replace(folder, "<tmp>")
                    row["seconds"] = round(row["seconds"], 2)
                    results.append(row)
                    if row["outcome"] != "ok":
                        print(
                            f"{row['outcome']:>22} | {row['group']} | {row['case']} | {row['detail'][:160]}", flush=True
                        )
        finally:
            os.chdir(old)
    categories = [
        "traceback",
        "raw API exception",
        "silently wrong answer",
        "data lost",
        "messy refusal",
        "refused a valid input",
    ]
    table = {group: {c: 0 for c in ["cases", *categories]} for group in dict.fromkeys(r["group"] for r in results)}
    for r in results:
        table[r["group"]]["cases"] += 1
        if r["outcome"] != "ok":
            table[r["group"]][r["outcome"]] += 1
    totals = {c: sum(row[c] for row in table.values()) for c in ["cases", *categories]}
    return {
        "command": "python experiments/fuzz_cli.py",
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "runtime_s": round(time.perf_counter() - start, 1),
        "totals": totals,
        "by_group": table,
        "failures": [r for r in results if r["outcome"] != "ok"],
        "cases": results,
    }


SCHEMA_GROUPS = {"structure", "ranges", "contradictions", "no-op runs", "text injection"}
FAULT_GROUPS = {"faults", "mixed outputs"}

if __name__ == "__main__":
    import sys

    # ``--schema``: only issue 28's schema classes (a few minutes), into fuzz_cli_schema.json.
    # ``--new-faults``: the faults and absurd results classes without the long optimize
    # runs of fault_cases and mixed_output_cases, into fuzz_cli_new_faults.json.
    flag = next((flag for flag in ("--schema", "--new-faults") if flag in sys.argv[1:]), None)
    only = {"--schema": SCHEMA_GROUPS, "--new-faults": {"faults", "absurd results"}, None: None}[flag]
    report = run(only)
    if flag is not None:
        OUT = OUT.with_name(f"fuzz_cli_{flag[2:].replace('-', '_')}.json")
        report["command"] += f" {flag}"
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(report, indent=1))
    print(json.dumps({"totals": report["totals"], "by_group": report["by_group"]}, indent=1))
    print(OUT)
