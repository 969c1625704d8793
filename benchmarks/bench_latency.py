"""Command-line latency: ``--help``, ``--version``, a first against a repeat call of
``helmetopt drop`` and ``helmetopt evaluate``, and the time from starting ``helmetopt
optimize`` (the built-in default) to its iteration-0 progress line, first and repeat;
each a fresh process, all with one new temporary compilation cache (so the first call
is a cold start and the repeat is what a user sees every day after).

Run: python benchmarks/bench_latency.py [--repeats 3] [--skip-evaluate] [--skip-optimize]
[--baseline CHECKOUT] (writes benchmarks/out/bench_latency.json)

``--baseline`` times another checkout of helmetopt (e.g. main's) in the same run, each
of its calls next to the same call of this one (its own fresh cache), so that a busy
host slows both alike; ``--without-store`` adds a third variant, this checkout with its
stored programs off (JAX's persistent cache alone), which measures what the program
store saves.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "out" / "bench_latency.json"
DROP = ["drop", "--speed", "5.5", "--stroke", "0.04", "--json"]
EVALUATE = ["evaluate", "--helmet", "foam", "--json"]
OPTIMIZE = ["optimize", "--no-resume"]
ITERATION_0 = re.compile(r"^adam iter +0 .*time ([0-9.]+) s")
"""The loop's first progress line; its ``time`` is seconds since the loop started."""


WITHOUT_STORE = (
    "import sys; from helmetopt import _programs; _programs.set_folder = lambda *a, **k: None; "
    "from helmetopt.cli.main import main; sys.exit(main(sys.argv[1:]))"
)
"""``helmetopt`` with :func:`helmetopt._programs.set_folder` made a no-op: the compilation
cache without stored programs."""


def helmetopt_command(env: dict) -> list[str]:
    """How to start helmetopt in ``env`` (``HELMETOPT_BENCH_NO_STORE`` set: without stored programs)."""
    if env.get("HELMETOPT_BENCH_NO_STORE"):
        return [sys.executable, "-c", WITHOUT_STORE]
    return [sys.executable, "-m", "helmetopt"]


def timed(argv: list[str], env: dict) -> tuple[float, str]:
    """Wall time [s] of ``python -m helmetopt ARGV`` and its stdout (it must succeed)."""
    start = time.perf_counter()
    result = subprocess.run([*helmetopt_command(env), *argv], capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"helmetopt {' '.join(argv)} failed:\n{result.stderr}")
    return elapsed, result.stdout


def _wall(command: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, env=env, capture_output=True)
    return time.perf_counter() - start


def until_iteration_0(argv: list[str], env: dict, out: Path) -> dict:
    """Seconds from starting ``python -m helmetopt ARGV --out OUT`` to its iteration-0
    line on stderr (the process is then stopped), the loop's own time of that line, and
    each earlier stderr line with its arrival time: where the wait went."""
    start = time.perf_counter()
    process = subprocess.Popen(
        [*helmetopt_command(env), *argv, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines = []
    try:
        for line in process.stderr:
            arrived = time.perf_counter() - start
            lines.append([round(arrived, 2), line.rstrip()])
            match = ITERATION_0.match(line)
            if match:
                return {"iteration_0_s": arrived, "loop_time_s": float(match.group(1)), "stderr": lines}
    finally:
        process.kill()
        process.wait()
    raise SystemExit(
        f"helmetopt {' '.join(argv)} ended without an iteration-0 line:\n" + "\n".join(text for _, text in lines)
    )


def each(envs: dict, call) -> dict:
    """``call(name, env)`` for every variant in turn: interleaved, a load spike on the
    host slows the variants' same call alike."""
    return {name: call(name, env) for name, env in envs.items()}


def first_and_repeats(argv: list[str], envs: dict, repeats: int) -> dict:
    firsts = each(envs, lambda name, env: timed(argv, env))
    again = [each(envs, lambda name, env: timed(argv, env)) for _ in range(repeats)]
    results = {}
    for name, (first, out) in firsts.items():
        times = [run[name][0] for run in again]
        # The cache must not change a number: every repeat prints what the first printed.
        assert all(json.loads(run[name][1]) == json.loads(out) for run in again), (name, argv)
        results[name] = {"first_s": first, "repeat_s": times, "repeat_best_s": min(times)}
    return results


def best(envs: dict, repeats: int, call) -> dict:
    runs = [each(envs, call) for _ in range(repeats)]
    return {name: min(run[name] for run in runs) for name in envs}


def measure(envs: dict, caches: dict, args) -> dict:
    """Every latency of every variant (an ``env`` with its checkout's ``PYTHONPATH``,
    and the cache folder ``caches[name]``), by variant."""
    results = {name: {} for name in envs}

    def put(key, values):
        for name, value in values.items():
            results[name][key] = value

    put("help_s", best(envs, args.repeats, lambda name, env: timed(["--help"], env)[0]))
    put("version_s", best(envs, args.repeats, lambda name, env: timed(["--version"], env)[0]))
    put("drop", first_and_repeats(DROP, envs, args.repeats))
    if not args.skip_evaluate:
        put("evaluate", first_and_repeats(EVALUATE, envs, args.repeats))
    if not args.skip_optimize:
        runs = [
            each(envs, lambda name, env, i=i: until_iteration_0(OPTIMIZE, env, caches[name] / f"run{i}"))
            for i in range(1 + args.repeats)
        ]
        put(
            "optimize",
            {
                name: {
                    "first": runs[0][name],
                    "repeats": [run[name] for run in runs[1:]],
                    "repeat_best_iteration_0_s": min(run[name]["iteration_0_s"] for run in runs[1:]),
                }
                for name in envs
            },
        )
    # The floor under any command that simulates: starting Python and importing the
    # numerical libraries, with nothing of helmetopt run.
    floor = [sys.executable, "-c", "import jax, equinox, diffrax; jax.numpy.zeros(1)"]
    put("import_floor_s", best(envs, args.repeats, lambda name, env: _wall(floor, env)))
    put("drop_no_cache_s", each(envs, lambda name, env: timed(DROP, dict(env, HELMETOPT_NO_CACHE="1"))[0]))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-evaluate", action="store_true", help="no evaluate (its first call is ~40 s)")
    parser.add_argument("--skip-optimize", action="store_true", help="no optimize (its first call is ~1-2 min)")
    parser.add_argument("--baseline", type=Path, help="another checkout of helmetopt, timed in the same run")
    parser.add_argument("--without-store", action="store_true", help="also this checkout without stored programs")
    args = parser.parse_args()
    variants = {"this": {"PYTHONPATH": str(ROOT)}}
    if args.without_store:
        variants["this_without_store"] = {"PYTHONPATH": str(ROOT), "HELMETOPT_BENCH_NO_STORE": "1"}
    if args.baseline is not None:
        variants["baseline"] = {"PYTHONPATH": str(args.baseline.resolve())}
    from _common import speed_probe

    results = {"speed_probe_at_start": speed_probe()}
    with tempfile.TemporaryDirectory() as folder:
        # A neutral working folder: ``python -m`` puts the working folder first on
        # sys.path, so run from a checkout it would import that checkout's helmetopt
        # whatever PYTHONPATH says.
        os.chdir(folder)
        caches = {name: Path(folder) / name for name in variants}
        envs = {}
        for name, extra in variants.items():
            envs[name] = dict(os.environ, HELMETOPT_CACHE_DIR=str(caches[name]), JAX_PLATFORMS="cpu", **extra)
            envs[name].pop("HELMETOPT_NO_CACHE", None)
        measured = measure(envs, caches, args)
    results.update(measured["this"])
    results["variants"] = {name: values for name, values in measured.items() if name != "this"}
    results["speed_probe_at_end"] = speed_probe()
    results["commands"] = {"drop": " ".join(DROP), "evaluate": " ".join(EVALUATE), "optimize": " ".join(OPTIMIZE)}
    if args.baseline is not None:
        results["baseline_checkout"] = str(args.baseline)
    results["machine"] = {
        "cores": os.cpu_count(),
        "load_average_1min_at_end": os.getloadavg()[0],
        "python": sys.version.split()[0],
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
    }
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
