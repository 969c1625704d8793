"""3-D impactor (issue 30 item 8): the 24-test forward in JAX against scipy at matched accuracy.

Run: ``python benchmarks/bench_impactor3d.py [--quick] [--solver rk4]`` (writes
benchmarks/out/bench_impactor3d.json, or bench_impactor3d_quick.json; ``--quick``: the
8 tests at 9.3 m/s instead of 24, one timing round, no value+grad; ``--solver rk4``:
the JAX side runs ``FIXED_STEP_SOLVER_3D`` instead of ``SOLVER_3D``, and the JSON's
name ends in ``_rk4``).

- The model: the 3-D impactor with the liquid helmet's liner
  (``impactor3d_for_test``), every test of the NFL matrix.
- JAX: ``evaluate_impacts3d`` (``SOLVER_3D``: Tsit5 + PID, rtol 1e-6, 301 samples over
  30 ms; or ``FIXED_STEP_SOLVER_3D``: RK4 at 6.25 us, the same samples), vmapped over
  the tests and jitted, warm, metrics included.
- Accuracy: the worst relative error over the tests of the peak metrics
  (:data:`PEAKS`) against a Tsit5 reference at rtol 1e-10, scored by the same code on
  the same sample times; first for the JAX solver, then for each scipy method at each
  rtol of ``_common.RTOL_LADDER`` (atol = ``ATOL_OVER_RTOL`` rtol, as the planar
  baselines), loosest first, until its error is at most the JAX solver's.
- scipy: ``solve_ivp`` with RK45, LSODA and Radau on the same right-hand side,
  test after test. The right-hand side is the model's ``vector_field`` on the flat
  state, compiled once by XLA on the CPU (one ~10-20 us dispatch a call; the model's
  values enter as one flat array): faster than a NumPy port of the same 3-D laws would
  be, so this flatters the baselines. LSODA and Radau estimate the Jacobian by finite
  differences. Timed on trajectories only (no metrics), which flatters them again.
- Value+grad: ``jax.value_and_grad`` of the mean DAMAGE over the tests with respect to
  the liner's pad parameters (every float leaf of the liquid dampers), warm, over the
  warm forward; its first call (trace + compile) is the optimiser step's compile time,
  split into lowering and XLA's compile (wall and this process's CPU seconds: on a busy
  host the wall time is several times the CPU time). The gradient is checked finite,
  and its component along one leaf (every element's hydraulic constant, scaled
  together) against central differences of the forward.
For equal resources run it on one core (``taskset -c 1``): scipy uses one.
"""

import argparse
import time

import _common
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from scipy.integrate import solve_ivp

import helmetopt  # noqa: F401
from helmetopt.constants import STANDARD_GRAVITY_M_S2
from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data
from helmetopt.scenarios.impactor3d_score import (
    FIXED_STEP_SOLVER_3D,
    SOLVER_3D,
    evaluate_impacts3d,
    score_kinematics3d,
)
from helmetopt.scenarios.matrix import MATRIX_TO_J211_SIGNS, HeadKinematics, load_test_matrix
from helmetopt.solvers import Tsit5Solver

PEAKS = ("peak_linear_accel_g", "peak_angular_velocity_rad_s", "peak_angular_accel_rad_s2", "hic15", "damage")
"""The peak metrics compared (MPS95 is left out: the strain network's features count
local extrema, so a tolerance can move it by steps rather than by integration error)."""
REFERENCE = Tsit5Solver(
    duration_s=SOLVER_3D.duration_s, num_samples=SOLVER_3D.num_samples, rtol=1e-10, atol=1e-13, max_steps=1 << 17
)
LADDER_START = 1e-4
"""scipy rungs tried start here (looser ones are far off the JAX solver's error)."""


def stacked_models(tests) -> tuple:
    matrix = load_test_matrix()
    data = load_impactor3d_data()
    models = [impactor3d_for_test(matrix, i, "liquid", data) for i in tests]
    stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)
    return models, stacked, jnp.asarray(matrix.speed_m_s)[jnp.asarray(tests)]


def flat_rhs(models, speeds):
    """A compiled flat right-hand side ``rhs(theta, y)`` shared by every test (the
    model's arrays raveled into ``theta``), each test's ``theta`` and flat initial
    state, and each test's state unraveller."""
    _, unravel_model = ravel_pytree(models[0])
    _, unravel_state = ravel_pytree(models[0].initial_state(speeds[0]))

    @jax.jit
    def rhs(theta, y):
        model = unravel_model(theta)
        flat, _ = ravel_pytree(model.vector_field(0.0, unravel_state(y), None))
        return flat

    thetas = [np.asarray(ravel_pytree(m)[0]) for m in models]
    starts = [np.asarray(ravel_pytree(m.initial_state(v))[0]) for m, v in zip(models, speeds, strict=True)]
    return rhs, thetas, starts, unravel_state


def scipy_loop(rhs, thetas, starts, method: str, rtol: float):
    """Run ``method`` over every test; wall time [s], calls, states at the sample times."""
    t_eval = np.asarray(SOLVER_3D.sample_times_s())
    cpu = jax.devices("cpu")[0]
    states, calls = [], 0
    with jax.default_device(cpu):
        start = time.perf_counter()
        for theta, y0 in zip(thetas, starts, strict=True):
            theta_dev = jax.device_put(theta, cpu)

            def f(t, y, theta_dev=theta_dev):
                return np.asarray(rhs(theta_dev, y))

            solution = solve_ivp(
                f,
                (0.0, SOLVER_3D.duration_s),
                y0,
                method=method,
                rtol=rtol,
                atol=_common.ATOL_OVER_RTOL * rtol,
                t_eval=t_eval,
            )
            assert solution.success, solution.message
            calls += solution.nfev
            states.append(solution.y.T)
        wall = time.perf_counter() - start
    return wall, calls, np.stack(states)


def state_scorer(unravel_state):
    """Peak metrics of tabulated flat states (tests x samples x n), by the same
    kinematics and scoring code as ``simulate_impact3d``."""
    signs = jnp.asarray(MATRIX_TO_J211_SIGNS)
    times = SOLVER_3D.sample_times_s()

    def one(model, flat_states):
        ys = jax.vmap(unravel_state)(flat_states)
        accel, omega, alpha = jax.vmap(model.head_kinematics_head_axes)(ys)
        kinematics = HeadKinematics(times, signs * accel / STANDARD_GRAVITY_M_S2, signs * omega, signs * alpha)
        return {key: value for key, value in score_kinematics3d(kinematics).items() if key in PEAKS}

    return jax.jit(jax.vmap(one))


def peaks(metrics) -> dict:
    return {key: np.asarray(metrics[key]) for key in PEAKS}


def split_compile(function, *args) -> tuple[dict, object]:
    """Lowering and compile times of ``jax.jit(function)`` [s, wall and CPU], and the
    compiled program."""
    wall, cpu = time.perf_counter(), time.process_time()
    lowered = jax.jit(function).lower(*args)
    lowered_wall, lowered_cpu = time.perf_counter(), time.process_time()
    compiled = lowered.compile()
    times = {
        "lower_wall_s": lowered_wall - wall,
        "lower_cpu_s": lowered_cpu - cpu,
        "compile_wall_s": time.perf_counter() - lowered_wall,
        "compile_cpu_s": time.process_time() - lowered_cpu,
        "stablehlo_lines": lowered.as_text().count("\n"),
    }
    return times, compiled


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="8 tests, one round, no value+grad")
    parser.add_argument("--solver", choices=("tsit5", "rk4"), default="tsit5", help="the JAX side's solver")
    args = parser.parse_args()
    solver = FIXED_STEP_SOLVER_3D if args.solver == "rk4" else SOLVER_3D
    matrix = load_test_matrix()
    tests = [i for i in range(matrix.num_tests) if not args.quick or np.isclose(matrix.speed_m_s[i], 9.3)]
    models, stacked, speeds = stacked_models(tests)
    results = {"tests": len(tests), "helmet": "liquid", "solver": solver.record()}

    forward = jax.jit(lambda m, v: evaluate_impacts3d(m, v, solver))
    results["forward_first_call_s"] = _common.first_call_s(forward, stacked, speeds)
    jax_peaks = peaks(forward(stacked, speeds))
    reference_forward = jax.jit(lambda m, v: evaluate_impacts3d(m, v, REFERENCE))
    reference_metrics = reference_forward(stacked, speeds)
    assert bool(np.all(reference_metrics["succeeded"])), "the reference solve failed"
    reference = peaks(reference_metrics)
    target = _common.worst_relative_error(jax_peaks, reference)
    results["jax_worst_peak_error"] = target
    print(f"JAX forward compile {results['forward_first_call_s']:.1f} s, worst peak error {target:.2e}", flush=True)

    rhs, thetas, starts, unravel_state = flat_rhs(models, np.asarray(speeds))
    score = state_scorer(unravel_state)
    chosen = {}
    for method in _common.SCIPY_METHODS:
        errors = {}
        for rtol in [r for r in _common.RTOL_LADDER if r <= LADDER_START]:
            wall, calls, states = scipy_loop(rhs, thetas, starts, method, rtol)
            errors[rtol] = _common.worst_relative_error(peaks(score(stacked, jnp.asarray(states))), reference)
            print(f"{method} rtol {rtol:.0e}: error {errors[rtol]:.2e}, {wall:.1f} s, {calls} calls", flush=True)
            if errors[rtol] <= target:
                break
        chosen[method] = _common.ladder_result(errors, target)
    results["scipy"] = chosen

    rounds = []
    for _ in range(1 if args.quick else 2):
        scipy_s = {}
        for method, record in chosen.items():
            wall, calls, _ = scipy_loop(rhs, thetas, starts, method, record["rtol"])
            scipy_s[method] = wall
            record["rhs_calls"] = calls
        forward_s = _common.best_time_s(forward, stacked, speeds, repeats=5)
        rounds.append(_common.round_record(scipy_s, forward_s, "jax_forward_s"))
        print(rounds[-1], flush=True)
    results["rounds"] = rounds
    results["ratio_fastest_scipy"] = min(r["ratio_fastest_scipy"] for r in rounds)

    if not args.quick:
        pad_leaves, pad_static = eqx.partition(stacked.liner.pads, eqx.is_inexact_array)

        def objective(pad_values):
            pads = eqx.combine(pad_values, pad_static)
            model = eqx.tree_at(lambda m: m.liner.pads, stacked, pads)
            return jnp.mean(evaluate_impacts3d(model, speeds, solver)["damage"])

        start = time.perf_counter()
        split, value_and_grad = split_compile(jax.value_and_grad(objective), pad_leaves)
        value, gradient = jax.block_until_ready(value_and_grad(pad_leaves))
        results["value_and_grad_first_call_s"] = time.perf_counter() - start
        results["value_and_grad_compile"] = split
        results["value_and_grad_s"] = _common.best_time_s(value_and_grad, pad_leaves, repeats=3)
        flat_gradient = np.concatenate([np.ravel(leaf) for leaf in jax.tree.leaves(gradient)])
        results["gradient_finite"] = bool(np.all(np.isfinite(flat_gradient)))
        # One leaf, along itself: d objective / d scale of every hydraulic constant.
        leaf = pad_leaves.hydraulic_constant_N_s2_m2
        along = float(jnp.sum(gradient.hydraulic_constant_N_s2_m2 * leaf))

        def value_at(scale):
            # The warm forward's program (same shapes): no compile of its own.
            pads = eqx.tree_at(lambda p: p.hydraulic_constant_N_s2_m2, stacked.liner.pads, leaf * scale)
            return float(jnp.mean(forward(eqx.tree_at(lambda m: m.liner.pads, stacked, pads), speeds)["damage"]))

        step = 1e-3
        plus, minus = value_at(1 + step), value_at(1 - step)
        central = (plus - minus) / (2 * step)
        results["gradient_check"] = {
            "leaf": "hydraulic_constant_N_s2_m2 (all elements scaled together)",
            "objective": float(value),
            "autodiff": along,
            "central_difference": central,
            "fd_step": step,
            "relative_difference": abs(along - central) / max(abs(central), 1e-300),
        }
        results["forward_s_same_window"] = _common.best_time_s(forward, stacked, speeds, repeats=5)
        results["value_and_grad_over_forward"] = results["value_and_grad_s"] / results["forward_s_same_window"]
        print({k: results[k] for k in results if k.startswith("value") or k.endswith("window")}, flush=True)

    results["targets"] = {
        "forward_over_fastest_scipy_ge_100": results["ratio_fastest_scipy"] >= 100,
        "value_and_grad_over_forward_le_5": results.get("value_and_grad_over_forward", float("nan")) <= 5,
        "step_compile_le_20_s": results.get("value_and_grad_first_call_s", float("nan")) <= 20,
    }
    suffix = ("_quick" if args.quick else "") + ("_rk4" if args.solver == "rk4" else "")
    path = _common.write(f"bench_impactor3d{suffix}", results)
    print(path, flush=True)


if __name__ == "__main__":
    main()
