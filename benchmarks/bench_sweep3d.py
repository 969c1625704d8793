"""Rate and memory of ``helmetopt sweep --model 3d`` (issue 30 item 8's 10^6-impact sweep).

Runs the command in fresh processes, liquid helmet, default (ASSUMED) 3-D distribution,
one chunk size: a warm-up that compiles and fills the compilation cache, then each
``--samples`` in turn (loading the compiled program from the cache). Per run: wall time,
the child's CPU time (user + system, all its threads: from ``RUSAGE_CHILDREN``), the
summary's peak resident memory. The rate is the difference of two runs,
``(N2 - N1) / (t2 - t1)``, so start-up, cache load and the first chunk cancel; per core
it is impacts per CPU second. The 10^6 estimate is the rate's extrapolation.

Writes benchmarks/out/bench_sweep3d.json (or ``--json-name``). Run:
``python benchmarks/bench_sweep3d.py [--samples 1000 10000] [--chunk 64]``.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import OUT, machine  # noqa: E402


def _sweep(samples: int, chunk: int, out: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    command = [sys.executable, "-m", "helmetopt", "sweep", "--model", "3d", "--helmet", "liquid"]
    command += ["--samples", str(samples), "--chunk", str(chunk), "--out", str(out), "--json"]
    # stderr (progress) passes through, so a run stopped early still shows its rate
    result = subprocess.run(command, stdout=subprocess.PIPE, text=True, cwd=out.parent)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if result.returncode != 0:
        raise RuntimeError(f"sweep of {samples} impacts exited {result.returncode}")
    summary = json.loads(result.stdout)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(
        f"[bench_sweep3d] {samples} impacts: {wall:.1f} s wall, {cpu:.1f} s CPU, "
        f"peak {summary['peak_memory_MiB']:.0f} MiB",
        file=sys.stderr,
        flush=True,
    )
    return {
        "samples": samples,
        "chunk": chunk,
        "wall_s": wall,
        "cpu_s": cpu,
        "peak_memory_MiB": summary["peak_memory_MiB"],
        "load_average_1min_after": os.getloadavg()[0],
        "summary": {k: summary[k] for k in ("bottomed_out_fraction", "strain_out_of_distribution_fraction")}
        | {name: {k: m[k] for k in ("mean", "p95", "max")} for name, m in summary["metrics"].items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--chunk", type=int, default=64)
    parser.add_argument("--json-name", default="bench_sweep3d.json", help="output file in benchmarks/out")
    args = parser.parse_args()
    host = machine()
    with tempfile.TemporaryDirectory() as folder:
        runs = [_sweep(args.chunk, args.chunk, Path(folder) / "warm")]
        runs += [_sweep(n, args.chunk, Path(folder) / f"n{n}") for n in args.samples]
    first, last = runs[1], runs[-1]
    rate = (last["samples"] - first["samples"]) / (last["wall_s"] - first["wall_s"])
    per_core = (last["samples"] - first["samples"]) / (last["cpu_s"] - first["cpu_s"])
    result = {
        "machine": host,
        "runs": runs,
        "impacts_per_s_wall": rate,
        "impacts_per_cpu_s": per_core,
        "estimated_1e6_wall_h": 1e6 / rate / 3600,
        "estimated_1e6_cpu_h": 1e6 / per_core / 3600,
        "peak_memory_growth_MiB": last["peak_memory_MiB"] - first["peak_memory_MiB"],
    }
    OUT.mkdir(exist_ok=True)
    (OUT / args.json_name).write_text(json.dumps(result, indent=2))
    print(json.dumps({k: v for k, v in result.items() if k not in ("machine", "runs")}, indent=2))


if __name__ == "__main__":
    main()
