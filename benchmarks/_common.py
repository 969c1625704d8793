"""Shared pieces of the benchmarks: machine description, warm timing, JSON output."""

import json
import os
import platform
import time
from pathlib import Path

import jax
import numpy as np
from scipy.integrate import solve_ivp

OUT = Path(os.environ.get("HELMETOPT_BENCH_OUT", Path(__file__).resolve().parent / "out"))
"""Where the JSONs go: benchmarks/out, or ``$HELMETOPT_BENCH_OUT`` (gpu_check.sh)."""


def speed_probe() -> dict:
    """Fixed reference workloads timed now (:func:`best_time_s`, 3 runs, seconds): a
    pure-Python loop of 3e6 additions and ten 300 x 300 float64 NumPy matmuls. The
    development guest's host is shared, and on busy days both run several times slower;
    these say which kind of day a JSON's figures come from."""

    def python_loop():
        total = 0
        for i in range(3_000_000):
            total += i

    matrix = np.random.default_rng(0).random((300, 300))
    return {
        "python_loop_3e6_adds_s": best_time_s(python_loop, repeats=3),
        "numpy_10_matmuls_300_s": best_time_s(lambda: [matrix @ matrix for _ in range(10)], repeats=3),
    }


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "speed_probe": speed_probe(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }


def best_time_s(function, *args, repeats: int = 5) -> float:
    """Best wall time [s] of ``function(*args)`` over ``repeats`` warm calls."""
    jax.block_until_ready(function(*args))
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function(*args))
        best = min(best, time.perf_counter() - start)
    return best


def first_call_s(function, *args) -> float:
    """Wall time [s] of the first (tracing + compiling) call."""
    start = time.perf_counter()
    jax.block_until_ready(function(*args))
    return time.perf_counter() - start


def write(name: str, payload: dict) -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    path.write_text(json.dumps({"machine": machine(), **payload}, indent=2))
    return path


SCIPY_METHODS = ("RK45", "LSODA", "Radau")
"""The scipy baselines: the explicit default, the stiffness-switching Adams/BDF code and
the implicit Radau IIA (both implicit codes with scipy's finite-difference Jacobian)."""
RTOL_LADDER = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
"""Relative tolerances tried for each scipy method, loosest first; atol is
``ATOL_OVER_RTOL`` times rtol (m, m/s, J)."""
ATOL_OVER_RTOL = 1e-2


def scipy_loop(problems, horizon_s: float, t_eval=None, method: str = "RK45", rtol: float = 1e-8):
    """A scipy baseline, prepared: ``solve_ivp`` (``method``, ``rtol``, atol =
    ``ATOL_OVER_RTOL * rtol``) over ``[0, horizon_s]`` for each
    ``(LinearContactSystem, y0)``, one after the other, with the right-hand side
    ``A y + B F(C_s y, C_w y)`` from NumPy matrices and the jitted contact law (~10 us of
    dispatch per call), on the CPU whatever JAX's default device (scipy is a CPU
    baseline; a GPU round trip per call would slow it unfairly). Returns a function
    that runs the loop once and returns its wall time [s] (not that of building it),
    the total number of right-hand-side calls and the states at ``t_eval`` (one
    ``(n_times, n_states)`` array per problem)."""
    cpu = jax.devices("cpu")[0]
    prepared = []
    for system, y0 in problems:
        forces = jax.jit(lambda s, w, system=system: system.contact_forces_N(s, w))
        k = system.impulse_matrix.shape[1]
        with jax.default_device(cpu):
            forces(np.zeros(k), np.zeros(k))
        matrices = [
            np.asarray(m)
            for m in (system.state_matrix, system.impulse_matrix, system.stroke_matrix, system.rate_matrix)
        ]
        prepared.append((matrices, forces, np.asarray(y0)))

    def run_once() -> tuple[float, int, list[np.ndarray]]:
        with jax.default_device(cpu):
            return _run(prepared)

    def _run(prepared) -> tuple[float, int, list[np.ndarray]]:
        calls = 0
        states = []
        start = time.perf_counter()
        for (a, b, c_s, c_w), forces, y0 in prepared:

            def rhs(t, y, a=a, b=b, c_s=c_s, c_w=c_w, forces=forces):
                return a @ y + b @ np.asarray(forces(c_s @ y, c_w @ y))

            solution = solve_ivp(
                rhs, (0.0, horizon_s), y0, method=method, rtol=rtol, atol=ATOL_OVER_RTOL * rtol, t_eval=t_eval
            )
            assert solution.success, solution.message
            calls += solution.nfev
            states.append(solution.y.T)
        return time.perf_counter() - start, calls, states

    return run_once


def round_record(scipy_s: dict[str, float], forward_s: float, forward_name: str) -> dict:
    """One timing round: each scipy method's loop time [s], the forward's best time [s]
    (under ``forward_name``), the fastest method and its ratio to the forward."""
    fastest = min(scipy_s, key=scipy_s.get)
    return {
        "scipy_loop_s": scipy_s,
        forward_name: forward_s,
        "fastest_scipy": fastest,
        "ratio_fastest_scipy": scipy_s[fastest] / forward_s,
    }


def matched_rtol(errors_by_rtol: dict[float, float], target_error: float) -> tuple[float, bool]:
    """The loosest rtol of the ladder whose worst error is at most ``target_error``, and
    whether one was; otherwise the tightest rtol tried, flagged unmatched."""
    for rtol in sorted(errors_by_rtol, reverse=True):
        if errors_by_rtol[rtol] <= target_error:
            return rtol, True
    return min(errors_by_rtol), False


def ladder_result(errors_by_rtol: dict[float, float], target_error: float) -> dict:
    """A tolerance ladder's record: every error tried (by rtol), the chosen rtol
    (:func:`matched_rtol`), its worst error and whether it matched the target."""
    rtol, matched = matched_rtol(errors_by_rtol, target_error)
    return {
        "errors_by_rtol": {f"{r:.0e}": e for r, e in errors_by_rtol.items()},
        "rtol": rtol,
        "worst_error": errors_by_rtol[rtol],
        "matched": matched,
    }


def worst_relative_error(values: dict, reference: dict) -> float:
    """Largest ``|value / reference - 1|`` over every entry of every named array."""
    return max(float(np.max(np.abs(np.asarray(values[k]) / np.asarray(reference[k]) - 1))) for k in reference)
