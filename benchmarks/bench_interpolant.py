"""The orifice's monotone cubic inside a solver loop: how its segment is found.

``helmetopt.models.pads.orifice._monotone_cubic`` runs in every stage of every step of a
fluid damper's solve, and reverse mode differentiates it there. Three ways to find and
read the segment, each timed as the value and gradient (in the knot values) of a
3,000-step ``lax.scan`` over 24 lanes whose state update calls the interpolant twice
(the shape of a damper stroke driving its own area):

- ``search``: ``jnp.searchsorted`` (its default method, a loop) and indexing, the
  implementation before this benchmark;
- ``masked``: every segment's cubic evaluated, a mask keeping the one ``x`` lies in (no
  search, no gathers);
- ``counted`` (the library's): the interior knots at or below ``x`` counted, then clipped
  takes; the library's own function is timed.

All three must give the same value and gradient (checked here, to the bit for
``search`` against ``counted``). Per variant: lowering plus XLA compile and the warm
call, best of 2 rounds (compile) and of 5 calls (run). JSON: benchmarks/out/bench_interpolant.json.
Run: ``python benchmarks/bench_interpolant.py``.
"""

import time

import jax
import jax.numpy as jnp
import numpy as np
from _common import best_time_s, speed_probe, write

import helmetopt  # noqa: F401
from helmetopt.models.pads.orifice import _monotone_cubic, default_knot_fractions


def _slopes(x_knots, y_knots):
    secants = jnp.diff(y_knots) / jnp.diff(x_knots)
    interior = 2.0 / (1.0 / secants[:-1] + 1.0 / secants[1:])
    return jnp.concatenate([secants[:1], interior, secants[-1:]])


def _hermite(t):
    return (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2, t**2 * (3 - 2 * t), t**2 * (t - 1)


def search(x_knots, y_knots, x):
    slopes = _slopes(x_knots, y_knots)
    x = jnp.clip(x, x_knots[0], x_knots[-1])
    i = jnp.clip(jnp.searchsorted(x_knots, x, side="right") - 1, 0, x_knots.shape[0] - 2)
    h = x_knots[i + 1] - x_knots[i]
    h00, h10, h01, h11 = _hermite((x - x_knots[i]) / h)
    return h00 * y_knots[i] + h10 * h * slopes[i] + h01 * y_knots[i + 1] + h11 * h * slopes[i + 1]


def masked(x_knots, y_knots, x):
    h = jnp.diff(x_knots)
    slopes = _slopes(x_knots, y_knots)
    x = jnp.clip(x, x_knots[0], x_knots[-1])[..., None]
    inside = (x >= x_knots[:-1]) & ((x < x_knots[1:]) | (jnp.arange(h.shape[0]) == h.shape[0] - 1))
    h00, h10, h01, h11 = _hermite((x - x_knots[:-1]) / h)
    cubic = h00 * y_knots[:-1] + h10 * h * slopes[:-1] + h01 * y_knots[1:] + h11 * h * slopes[1:]
    return jnp.sum(jnp.where(inside, cubic, 0.0), axis=-1)


VARIANTS = {"search": search, "masked": masked, "counted": _monotone_cubic}
X_KNOTS = jnp.asarray(default_knot_fractions(8))
Y_KNOTS = -jnp.cumsum(jnp.linspace(0.2, 1.0, 8))


def value_and_gradient(interpolant):
    def loss(y_knots):
        def body(stroke, _):
            area = jnp.exp(interpolant(X_KNOTS, y_knots, stroke))
            stroke = stroke + 1e-3 * (1.0 - 10.0 * area) + 1e-4 * jnp.exp(interpolant(X_KNOTS, y_knots, 0.5 * stroke))
            return stroke, area

        _, areas = jax.lax.scan(body, jnp.linspace(0.0, 0.9, 24), None, length=3000)
        return jnp.sum(areas)

    return jax.jit(jax.value_and_grad(loss))


def main() -> None:
    records, results = {}, {}
    for _ in range(2):
        for name, interpolant in VARIANTS.items():
            start = time.perf_counter()
            compiled = value_and_gradient(interpolant).lower(Y_KNOTS).compile()
            compile_s = time.perf_counter() - start
            results[name] = jax.block_until_ready(compiled(Y_KNOTS))
            run_s = best_time_s(compiled, Y_KNOTS, repeats=5)
            best = records.get(name, {"compile_s": np.inf, "run_s": np.inf})
            records[name] = {"compile_s": min(compile_s, best["compile_s"]), "run_s": min(run_s, best["run_s"])}
    reference = jax.tree.leaves(results["search"])
    for name, result in results.items():
        difference = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(result), reference))
        records[name]["max_abs_difference_from_search"] = difference
        print(
            f"{name:8s} compile {records[name]['compile_s']:6.3f} s  run {1e3 * records[name]['run_s']:7.2f} ms  "
            f"|difference| {difference:.1e}"
        )
    if records["counted"]["max_abs_difference_from_search"] != 0.0:
        raise SystemExit("the counted interpolant differs from the search: it must give the same bits")
    path = write("bench_interpolant", {"speed_probe": speed_probe(), "variants": records})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
