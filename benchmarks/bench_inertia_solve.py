"""Euler's equations' 3 x 3 solve in the 3-D right-hand side: the closed form
(``rigid_body.solve_3x3``) against ``jnp.linalg.solve`` (LAPACK's LU), same run.

Run: ``cd benchmarks && taskset -c 1 python bench_inertia_solve.py`` (JSON:
benchmarks/out/bench_inertia_solve.json). The program: 200 evaluations of the liquid
liner's 3-D ``vector_field`` in one ``fori_loop`` (a solver's inner loop, no dispatch
between them), vmapped over the 24 NFL tests and over 1; each variant compiled once,
the two timed in alternation, best of 7 rounds. The two agree to round-off
(``tests/test_rigid_body.py``); the largest difference of their final states is
recorded.
"""

import time

import _common
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from bench_impactor3d import stacked_models

from helmetopt.models import rigid_body

EVALUATIONS = 200
ROUNDS = 7


def program(lanes: int, stacked, speeds):
    """The compiled loop over ``lanes`` tests and its arguments, with whichever
    ``rigid_body.solve_3x3`` is in place when it is traced."""
    models = jax.tree.map(lambda leaf: leaf[:lanes], stacked)
    y0 = jax.vmap(lambda model, speed: model.initial_state(speed))(models, speeds[:lanes])
    # 1 cm into the liner, so that the contacts carry load
    y0 = eqx.tree_at(lambda y: y.ram_position_m, y0, y0.ram_position_m + 0.01)
    rate = jax.vmap(lambda model, y: model.vector_field(0.0, y, None))

    def loop(models, y):
        def body(_, y):
            return jax.tree.map(lambda a, b: a + 1e-9 * b, y, rate(models, y))

        return jax.lax.fori_loop(0, EVALUATIONS, body, y)

    return jax.jit(loop).lower(models, y0).compile(), (models, y0)


def main() -> None:
    _, stacked, speeds = stacked_models(range(24))
    closed_form = rigid_body.solve_3x3
    results = {}
    for lanes in (1, 24):
        compiled = {}
        for name, solve in (("closed_form", closed_form), ("lapack_lu", jnp.linalg.solve)):
            rigid_body.solve_3x3 = solve
            compiled[name] = program(lanes, stacked, speeds)
        rigid_body.solve_3x3 = closed_form
        times = {name: [] for name in compiled}
        finals = {name: jax.block_until_ready(f(*args)) for name, (f, args) in compiled.items()}
        for _ in range(ROUNDS):
            for name, (f, args) in compiled.items():
                start = time.perf_counter()
                jax.block_until_ready(f(*args))
                times[name].append(time.perf_counter() - start)
        per_evaluation = {name: min(t) / EVALUATIONS * 1e6 for name, t in times.items()}
        a, b = (np.asarray(jax.flatten_util.ravel_pytree(finals[n])[0]) for n in compiled)
        results[f"{lanes}_lanes"] = {
            "us_per_evaluation": per_evaluation,
            "lapack_over_closed_form": per_evaluation["lapack_lu"] / per_evaluation["closed_form"],
            "max_abs_state_difference": float(np.max(np.abs(a - b))),
        }
        print(lanes, results[f"{lanes}_lanes"], flush=True)
    print(_common.write("bench_inertia_solve", {"evaluations": EVALUATIONS, "runs": results}), flush=True)


if __name__ == "__main__":
    main()
