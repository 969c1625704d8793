"""``helmetopt sweep``: Monte Carlo over random impact conditions, in bounded memory.

JAX and the models are imported when the command runs, after ``--distributed`` has
called ``jax.distributed.initialize``: importing the models builds default modules,
which starts JAX's backend, and a backend started first cannot join a distributed run.
"""

import argparse
import contextlib
import json
import resource
import sys
from pathlib import Path

from ..constants import HELMETS
from . import _progress
from ._common import (
    EXIT_SOLVER_FAILURE,
    emit,
    fail,
    hold_out,
    leave_at_once_on_failure,
    positive_float,
    stdout_to_stderr,
)
from ._launch import run_local_processes
from ._matrix import add_model_argument

MAX_SAMPLES = 10**9
"""Most impacts ``--samples`` and ``--chunk`` take (a run of days on one device)."""


def _positive_int(text: str) -> int:
    value = positive_float("count", "")(text)
    if value != int(value) or value > MAX_SAMPLES:
        raise argparse.ArgumentTypeError(f"expected a whole number in 1..{MAX_SAMPLES}, got {text}")
    return int(value)


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be a whole number, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"seed must be in 0..{2**32 - 1}, got {value}")
    return value


def _process_count(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_LOCAL_PROCESSES:
        raise argparse.ArgumentTypeError(f"expected 1..{MAX_LOCAL_PROCESSES} local processes, got {value}")
    return value


MAX_LOCAL_PROCESSES = 64
"""Most processes ``--processes`` starts on one host."""

DEFAULT_CHUNK = {"planar": 4096, "3d": 64}
"""Impacts per compiled batch when ``--chunk`` is not given, per ``--model``
(benchmarks/RESULTS.md; the 3-D model's adaptive lanes step together until the chunk's
slowest impact ends, and keep more per impact)."""


def default_chunk(samples: int, processes: int, model: str = "planar") -> int:
    """``--chunk`` when not given: :data:`DEFAULT_CHUNK`, or less so that each of
    ``processes`` gets at least one chunk of the ``samples`` impacts (the impacts do not
    depend on the chunk: only the speed does)."""
    return max(1, min(DEFAULT_CHUNK[model], -(-samples // processes)))


def register(commands) -> None:
    parser = commands.add_parser("sweep", help="Monte Carlo over random impact speeds and locations")
    parser.add_argument("--samples", type=_positive_int, required=True, help="number of random impacts")
    parser.add_argument("--helmet", choices=HELMETS, default="liquid", help="helmet technology")
    parser.add_argument(
        "--design",
        help="design.json of a fluid damper, or a liner design (helmetopt liner-design; the 3-D model); with "
        "--helmet liquid",
    )
    parser.add_argument(
        "--chunk",
        type=_positive_int,
        help="impacts per compiled batch (memory bound; speed only, not the result; default 4096, 64 with --model "
        "3d, or less so that every process gets a chunk)",
    )
    add_model_argument(parser, "the model a --design file was optimised on (a liner design: 3d), else planar")
    parser.add_argument("--seed", type=_seed, default=0, help="random seed (0 .. 2^32 - 1)")
    parser.add_argument(
        "--median-speed", type=positive_float("median speed", "m/s", "speed_m_s"), default=6.5, help="[m/s]"
    )
    parser.add_argument(
        "--speed-log-sd", type=positive_float("log-speed sd", "", "log_speed_sd"), default=0.25, help="[-]"
    )
    parser.add_argument(
        "--min-speed", type=positive_float("minimum speed", "m/s", "speed_m_s"), default=3.0, help="[m/s]"
    )
    parser.add_argument(
        "--max-speed", type=positive_float("maximum speed", "m/s", "speed_m_s"), default=11.0, help="[m/s]"
    )
    parser.add_argument("--out", default="results/sweep", help="output folder (summary JSON, histogram PNG)")
    parser.add_argument(
        "--distributed",
        action="store_true",
        help="one process of a multi-process run: call jax.distributed.initialize() first (SLURM's srun, or "
        "$JAX_COORDINATOR_ADDRESS, $JAX_NUM_PROCESSES and $JAX_PROCESS_ID)",
    )
    parser.add_argument(
        "--processes",
        type=_process_count,
        help="run as this many local processes under jax.distributed (127.0.0.1, one CPU device each) and merge "
        "their statistics",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.set_defaults(run=run)


def _resolve_model(args) -> None:
    """``--model`` when not given: the model the ``--design`` file was optimised on (a
    liner design: 3d, the only model that simulates one, which refuses ``--model
    planar``), else planar (:func:`~._matrix.resolved_model`, as ``evaluate`` takes it)."""
    from ._matrix import resolved_model

    args.model, args.model_source = resolved_model(args.model, args.design, "sweep")


def run(args) -> int:
    _resolve_model(args)
    if args.processes is not None:
        return _run_local_processes(args)
    if args.distributed:
        from ..parallel import initialize_distributed

        leave_at_once_on_failure()
        initialize_distributed()
    import jax

    from .._atomic import write_text_atomic
    from ..parallel import is_primary_process
    from ..scenarios.matrix import load_test_matrix
    from ..scenarios.sampling import ImpactDistribution
    from ._matrix import is_liner, read_any_design

    chunk = args.chunk if args.chunk is not None else default_chunk(args.samples, jax.process_count(), args.model)

    distribution = ImpactDistribution(args.median_speed, args.speed_log_sd, args.min_speed, args.max_speed)
    matrix = load_test_matrix()
    if args.design is not None and args.helmet != "liquid":
        fail(f"--design describes a fluid damper: use it with --helmet liquid, not {args.helmet!r}")
    design = None if args.design is None else read_any_design(args.design)
    if design is not None and not is_liner(design):
        from ._runs import read_checked_design

        design = read_checked_design(args.design)  # its own reader's errors, as before
    primary = is_primary_process()
    out = hold_out(args.out, ("sweep_summary.json", "sweep_histograms.png")) if primary else Path(args.out)
    sweep = _sweep3d if args.model == "3d" else _sweep_planar
    # Gloo announces its connections on the C stdout: keep stdout for the result.
    with stdout_to_stderr() if args.distributed else contextlib.nullcontext():
        try:
            stats, described, solver = sweep(args, matrix, design, chunk, distribution, _progress.enabled() and primary)
        except RuntimeError as error:
            fail(str(error), EXIT_SOLVER_FAILURE)
    if not primary:
        return 0  # process 0 writes and prints the merged result
    summary = {
        "helmet": args.helmet,
        "design_file": args.design,
        "model": args.model,
        "model_source": args.model_source,
        "seed": args.seed,
        "chunk": chunk,
        "distribution": described,
        "solver": solver.record(),
        "processes": jax.process_count(),
        **stats.summary(),
        "peak_memory_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    write_text_atomic(out / "sweep_summary.json", json.dumps(summary, indent=2))
    _plot_histograms(stats, out / "sweep_histograms.png", summary["samples"])
    summary["summary_file"] = str(out / "sweep_summary.json")
    if summary["strain_out_of_distribution_fraction"] > 0:
        from ..metrics.strain import extrapolation_warning

        share = f"{100 * summary['strain_out_of_distribution_fraction']:.2f} % of the impacts"
        z = summary["metrics"]["strain_max_abs_feature_z"]["max"]
        print(extrapolation_warning(z, share), file=sys.stderr)
    emit(summary, args.json, _render)
    return 0


def _sweep_planar(args, matrix, design, chunk: int, distribution, progress: bool):
    """The planar sweep: statistics, the distribution's record and the solver."""
    from ..scenarios.helmets import helmet_pads
    from ..scenarios.sweep import SWEEP_SOLVER, run_sweep, sweep_metrics_for

    def pads_for(batch):
        return helmet_pads(args.helmet, batch) if design is None else design.pads(batch)

    stats = run_sweep(matrix, sweep_metrics_for(pads_for), args.samples, chunk, args.seed, distribution, progress)
    described = {
        "note": "ASSUMED distribution, not fitted to on-field data",
        "median_speed_m_s": args.median_speed,
        "log_speed_sd": args.speed_log_sd,
        "min_speed_m_s": args.min_speed,
        "max_speed_m_s": args.max_speed,
        "locations": "uniform over " + ", ".join(matrix.location_names),
    }
    return stats, described, SWEEP_SOLVER


def _sweep3d(args, matrix, design, chunk: int, distribution, progress: bool):
    """The 3-D sweep (random strikes on the shell, docs/model.md section 16.10): the
    helmet's shell and liner, or the design's dampers on the liner elements of their
    regions; statistics, the distribution's record and the solver."""
    from ..scenarios import impactor3d_score
    from ..scenarios.impactor3d_liner import liner_impactor3d, liner_shear
    from ..scenarios.sampling3d import Impact3DDistribution
    from ..scenarios.sweep3d import helmet_impactor3d, run_sweep3d, sweep_metrics3d_for
    from ._matrix import is_liner

    solver = impactor3d_score.SOLVER_3D
    drawn = Impact3DDistribution(distribution)
    if design is not None and is_liner(design):
        model = liner_impactor3d(matrix, design.liner.elements(*liner_shear()))
    else:
        model = helmet_impactor3d(matrix, args.helmet, None if design is None else design.pads(matrix))
    metrics_for = sweep_metrics3d_for(model, solver)
    if progress:
        _progress.say("sweep: the first chunk compiles the 3-D model unless the compilation cache holds it (minutes)")
    stats = run_sweep3d(metrics_for, args.samples, chunk, args.seed, drawn, progress)
    return stats, drawn.record(), solver


def _child_arguments(args) -> list[str]:
    """The command line of one process of ``args``'s run (``--processes`` left out)."""
    words = ["sweep", "--distributed", "--samples", str(args.samples), "--helmet", args.helmet, "--model", args.model]
    words += ["--chunk", str(args.chunk), "--seed", str(args.seed), "--out", args.out]
    words += ["--median-speed", repr(args.median_speed), "--speed-log-sd", repr(args.speed_log_sd)]
    words += ["--min-speed", repr(args.min_speed), "--max-speed", repr(args.max_speed)]
    words += [] if args.design is None else ["--design", args.design]
    words += ["--json"] if args.json else []
    return words + (["--quiet"] if args.quiet else []) + (["--no-cache"] if args.no_cache else [])


def _run_local_processes(args) -> int:
    """``--processes N``: the same sweep as N local processes; process 0's output is the
    run's. Checks what it can before starting them (each pays a JAX start-up)."""
    if args.distributed:
        fail("--processes starts its own distributed run: leave out --distributed")
    if args.chunk is None:
        args.chunk = default_chunk(args.samples, args.processes, args.model)
    chunks = -(-args.samples // args.chunk)
    if chunks < args.processes:
        fail(
            f"--processes {args.processes} needs at least {args.processes} chunks, but {args.samples} samples in "
            f"chunks of {args.chunk} make {chunks}: give a --chunk of at most {args.samples // args.processes} "
            f"or fewer processes"
        )
    if args.design is not None and args.helmet != "liquid":
        fail(f"--design describes a fluid damper: use it with --helmet liquid, not {args.helmet!r}")
    from ._lock import check_output_folder

    check_output_folder(args.out, ("sweep_summary.json", "sweep_histograms.png"))
    return run_local_processes(_child_arguments(args), args.processes)


def _plot_histograms(stats, path: Path, samples: int) -> None:
    import numpy as np
    from matplotlib.figure import Figure

    from ..io.plots import save_figure
    from ..scenarios.sweep import HISTOGRAM_BINS, HISTOGRAM_RANGES

    rows = -(-len(HISTOGRAM_RANGES) // 4)
    figure = Figure(figsize=(14, 3 * rows))  # object API: no pyplot backend chosen or changed
    axes = figure.subplots(rows, 4)
    for axis, (name, upper) in zip(axes.flat, HISTOGRAM_RANGES.items()):
        edges = np.linspace(0.0, upper, HISTOGRAM_BINS + 1)
        axis.stairs(stats.histograms[name] / samples, edges, fill=True)
        axis.set_xlabel(name)
        axis.set_ylabel("fraction of impacts")
    for axis in axes.flat[len(HISTOGRAM_RANGES) :]:
        axis.axis("off")
    figure.suptitle(f"Monte Carlo sweep, {samples} impacts")
    figure.tight_layout()
    save_figure(figure, path, dpi=110)


def _render(s: dict) -> str:
    bottomed = 100 * s["bottomed_out_fraction"]
    model = "" if s["model"] == "planar" else f" ({s['model']} model)"
    lines = [f"sweep: {s['samples']} impacts, helmet {s['helmet']}{model}, bottomed out {bottomed:.2f} %"]
    extrapolated = 100 * s["strain_out_of_distribution_fraction"]
    lines.append(f"  MPS95/CSDM15 (KTH-trained network) outside its training spread on {extrapolated:.2f} % of impacts")
    lines.append(f"  {'metric':<30} {'mean':>10} {'sd':>10} {'p5':>10} {'p50':>10} {'p95':>10} {'max':>10}")
    for name, m in s["metrics"].items():
        lines.append(
            f"  {name:<30} {m['mean']:10.4g} {m['sd']:10.4g} {m['p5']:10.4g} {m['p50']:10.4g} {m['p95']:10.4g} "
            f"{m['max']:10.4g}"
        )
    lines.append("  expected concussions per 1000 impacts:")
    for name, value in s["expected_concussions_per_1000_impacts"].items():
        lines.append(f"    {name:<32} {value:.4g}")
    step = s["solver"]["step_s"]
    steps = f"{1e6 * step:g} us steps" if step is not None else f"adaptive, rtol {s['solver'].get('rtol')}"
    lines.append(f"  solver {s['solver']['name']}, {steps}")
    lines.append(f"  peak memory {s['peak_memory_MiB']:.0f} MiB; summary in {s['summary_file']}")
    return "\n".join(lines)
