"""A/B of the drop batch's layouts, interleaved in one process (issue 19 item 3).

Run: ``python benchmarks/bench_drop_layout.py [--batch N] [--rounds R]`` (prints; no JSON).
Three sides on the same drops (the A-P THIM on the closed-form damper of 40 mm, speeds
uniform in 3-10 m/s, :mod:`bench_throughput`'s drop):

- ``per-drop vmap``: the previous batch path, each drop vmapped through
  :meth:`ExponentialDIRKSolver.integrate` (every step's state and force stored, peaks
  taken afterwards), 1,024 per chunk, two Newton iterations;
- ``batch-major, 2 iterations``: :func:`drop_peaks_batch` (drops on the last axis,
  peaks in the scan's carry) with two Newton iterations;
- ``batch-major (default)``: :func:`drop_peaks_batch` as shipped.

Each round calls every side once; the table gives each side's best wall time and
process CPU time (all threads; it moves less than wall time with a shared machine's
load), their ratios to the first side, the per-round median of the wall ratio, and the
largest relative difference of each side's peaks from the first side's.
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import argparse
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from bench_throughput import PEAKS, SPEED_RANGE_M_S, _drop

from helmetopt.parallel import map_batch
from helmetopt.scenarios import DROP_BATCH_SOLVER, DropPeaks, drop_peaks_batch
from helmetopt.scenarios.drop_fast import head_on_pad_system, peak_observations
from helmetopt.solvers import ExponentialDIRKSolver

PREVIOUS_CHUNK = 1024


def per_drop_vmap(drop, speeds_m_s):
    """The previous batch path: :meth:`ExponentialDIRKSolver.integrate` per drop."""
    head = drop.head
    solver = ExponentialDIRKSolver(DROP_BATCH_SOLVER.step_s, DROP_BATCH_SOLVER.num_steps, 2, newton_iterations=2)

    def one(speed):
        final, _, maxima = solver.integrate(
            head_on_pad_system(head, drop.contact_force_N), head.initial_state(speed), peak_observations(head)
        )
        relative, spring, force, stroke = (jnp.max(leaf) for leaf in maxima)
        succeeded = jnp.all(jnp.isfinite(final))
        # The previous path did not measure its Newton residual.
        return DropPeaks(relative, spring, force, stroke, drop.bottomed_out(stroke), succeeded, jnp.nan)

    return map_batch(one, speeds_m_s, PREVIOUS_CHUNK)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--batch", type=int, default=10_000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    drop = _drop()
    two_iterations = ExponentialDIRKSolver(DROP_BATCH_SOLVER.step_s, DROP_BATCH_SOLVER.num_steps, 2, 2)
    sides = {
        "per-drop vmap": eqx.filter_jit(lambda s: per_drop_vmap(drop, s)),
        "batch-major, 2 iterations": eqx.filter_jit(lambda s: drop_peaks_batch(drop, s, two_iterations)),
        "batch-major (default)": eqx.filter_jit(lambda s: drop_peaks_batch(drop, s)),
    }
    speeds = jnp.asarray(np.random.default_rng(args.batch).uniform(*SPEED_RANGE_M_S, args.batch))
    peaks = {name: jax.block_until_ready(side(speeds)) for name, side in sides.items()}
    wall = {name: [] for name in sides}
    cpu = {name: [] for name in sides}
    for _ in range(args.rounds):
        for name, side in sides.items():
            start_wall, start_cpu = time.perf_counter(), time.process_time()
            jax.block_until_ready(side(speeds))
            wall[name].append(time.perf_counter() - start_wall)
            cpu[name].append(time.process_time() - start_cpu)
    first = next(iter(sides))
    print(f"{args.batch} drops, {args.rounds} rounds, load average {open('/proc/loadavg').read().split()[0]}")
    for name in sides:
        difference = max(float(jnp.max(jnp.abs(getattr(peaks[name], k) / getattr(peaks[first], k) - 1))) for k in PEAKS)
        per_round = np.median(np.asarray(wall[first]) / np.asarray(wall[name]))
        print(
            f"{name:>27}: {args.batch / min(wall[name]):9.0f} drops/s ({min(wall[first]) / min(wall[name]):.2f}x, "
            f"per-round median {per_round:.2f}x), CPU {min(cpu[name]) / args.batch * 1e6:6.1f} us per drop "
            f"({min(cpu[first]) / min(cpu[name]):.2f}x less), peaks within {difference:.1e} of {first}"
        )


if __name__ == "__main__":
    main()
