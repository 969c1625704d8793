"""NaN campaign: random valid fluid-damper designs x random impacts, every metric checked
for NaN and inf.

Run: ``python benchmarks/bench_nan_campaign.py [--designs N] [--impacts-per-design K]``
(default 10,000 designs x 2 impacts; writes benchmarks/out/bench_nan_campaign.json).

Each design is drawn across the whole range the design validator and the plausibility
checks allow (``helmetopt.io.design``, ``helmetopt._plausibility.RANGES``):

- knots: 2, 3, 8 or 16 (one compiled batch per count), at fractions of the stroke that
  start at 0 and strictly increase to at most 1 (the last one uniform in (0, 1]);
- orifice areas: log-uniform over the plausible 1e-9 to 1e-3 m^2, sorted strictly
  decreasing (the validator's monotone schedule);
- k_h: log-uniform over the plausible 1e-13 to 10 N s^2 m^2 (``rho A_p^3 / (2 C_d^2)``
  of oils and water through pistons of 1e-5 to 0.1 m^2, with margin; the default is
  1.8e-6);
- stroke D: log-uniform over the plausible 2 to 150 mm.

Impacts come from the sweep's sampler (:func:`helmetopt.scenarios.sampling.sample_impacts`):
the eight NFL locations equally likely, speeds over the whole plausible 0.1-20 m/s (a
log-normal of median 1.41 m/s and log-sd 2, truncated there, so both ends are drawn).
Each impact is scored by the sweep's batch path (:func:`evaluate_matrix` with the
batch solver) with its own design, and every float field of
:class:`~helmetopt.scenarios.matrix.MatrixMetrics` is counted for NaN and inf. A sample
of the designs is read back through ``design_from_record`` to check that the draw only
makes designs the validator accepts.
"""

import _host_devices  # noqa: F401, I001  (first: the device count is fixed when JAX starts)

import argparse
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import helmetopt  # noqa: F401  (float64)
from _common import write
from helmetopt._plausibility import RANGES
from helmetopt.io.design import design_from_record
from helmetopt.models.pads.fluid import FluidDamper
from helmetopt.models.pads.orifice import KnotOrifice
from helmetopt.scenarios.matrix import evaluate_matrix, load_test_matrix
from helmetopt.scenarios.sampling import ImpactDistribution, sample_impacts

KNOT_COUNTS = (2, 3, 8, 16)
IMPACTS = ImpactDistribution(
    median_speed_m_s=float(np.sqrt(RANGES["speed_m_s"].low * RANGES["speed_m_s"].high)),
    log_speed_sd=2.0,
    min_speed_m_s=RANGES["speed_m_s"].low,
    max_speed_m_s=RANGES["speed_m_s"].high,
)
CHECKED_BY_VALIDATOR = 50
"""Designs per knot count read back through the design validator."""


def _log_uniform(rng: np.random.Generator, quantity: str, size) -> np.ndarray:
    bounds = RANGES[quantity]
    draw = np.exp(rng.uniform(np.log(bounds.low), np.log(bounds.high), size=size))
    return np.clip(draw, bounds.low, bounds.high)  # exp(log(x)) may round past a bound by an ulp


def draw_designs(rng: np.random.Generator, count: int, knots: int) -> dict:
    """``count`` random valid designs with ``knots`` knots, as arrays with a leading
    design axis (fractions [count, knots], areas [count, knots], k_h, stroke [count])."""
    last = rng.uniform(0.0, 1.0, size=count)
    last = np.where(last == 0.0, 1.0, last)  # the draw is [0, 1): keep the last knot > 0
    inner = np.sort(rng.uniform(0.0, 1.0, size=(count, knots - 2)), axis=1) * last[:, None]
    fractions = np.concatenate([np.zeros((count, 1)), inner, last[:, None]], axis=1)
    areas = -np.sort(-_log_uniform(rng, "orifice_area_m2", (count, knots)), axis=1)
    # Ties (vanishingly rare) would break strict monotonicity and strict knot order: redraw.
    bad = (np.diff(fractions, axis=1) <= 0).any(axis=1) | (np.diff(areas, axis=1) >= 0).any(axis=1)
    if bad.any():
        again = draw_designs(rng, int(bad.sum()), knots)
        fractions[bad], areas[bad] = again["fractions"], again["areas_m2"]
    return {
        "fractions": fractions,
        "areas_m2": areas,
        "k_h": _log_uniform(rng, "hydraulic_constant_N_s2_m2", count),
        "stroke_m": _log_uniform(rng, "stroke_m", count),
    }


def pads_of(designs: dict) -> FluidDamper:
    """One fluid damper per design, stacked: the knot schedule through the same
    parameterisation as :meth:`KnotOrifice.from_areas`, vectorised over designs."""
    log_areas = np.log(designs["areas_m2"])
    raw = np.log(np.expm1(-np.diff(log_areas, axis=1)))
    orifice = KnotOrifice(jnp.asarray(designs["fractions"]), jnp.asarray(raw), jnp.asarray(log_areas[:, -1]))
    return FluidDamper(orifice, jnp.asarray(designs["stroke_m"]), jnp.asarray(designs["k_h"]))


def validator_accepts(designs: dict, rows) -> int:
    """How many of the designs ``rows`` ``design_from_record`` reads without error."""
    accepted = 0
    for i in rows:
        record = {
            "knot_stroke_m": (designs["fractions"][i] * designs["stroke_m"][i]).tolist(),
            "area_m2": designs["areas_m2"][i].tolist(),
            "max_stroke_m": float(designs["stroke_m"][i]),
            "k_h": float(designs["k_h"][i]),
        }
        design_from_record(record, "campaign")
        accepted += 1
    return accepted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=10_000)
    parser.add_argument("--impacts-per-design", type=int, default=2)
    parser.add_argument("--batch", type=int, default=2500, help="impacts per compiled call")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    matrix = load_test_matrix()
    evaluate = eqx.filter_jit(evaluate_matrix)
    designs_per_batch = args.batch // args.impacts_per_design
    batches = -(-args.designs // (designs_per_batch * len(KNOT_COUNTS)))
    counts = {}
    totals = {"designs": 0, "impacts": 0, "solver_failed": 0, "bottomed_out": 0, "validator_checked": 0}
    first_bad = None
    start = time.perf_counter()
    for knots in KNOT_COUNTS:
        for batch_index in range(batches):
            designs = draw_designs(rng, designs_per_batch, knots)
            if batch_index == 0:
                checked = range(min(CHECKED_BY_VALIDATOR, designs_per_batch))
                totals["validator_checked"] += validator_accepts(designs, checked)
            count = designs_per_batch * args.impacts_per_design
            impacts = sample_impacts(matrix, count, args.seed, IMPACTS, first=totals["impacts"])
            per_impact = {key: np.repeat(value, args.impacts_per_design, axis=0) for key, value in designs.items()}
            metrics = jax.block_until_ready(evaluate(impacts, pads_of(per_impact)))
            totals["designs"] += designs_per_batch
            totals["impacts"] += impacts.num_tests
            totals["solver_failed"] += int(np.sum(~np.asarray(metrics.solver_succeeded)))
            totals["bottomed_out"] += int(np.sum(np.asarray(metrics.bottomed_out)))
            for name, values in vars(metrics).items():
                values = np.asarray(values)
                if values.dtype.kind != "f":
                    continue  # bottomed_out, solver_succeeded
                counts.setdefault(name, {"nan": 0, "inf": 0})
                counts[name]["nan"] += int(np.isnan(values).sum())
                counts[name]["inf"] += int(np.isinf(values).sum())
                bad = np.flatnonzero(~np.isfinite(values))
                if first_bad is None and bad.size:
                    i = int(bad[0])
                    first_bad = {
                        "metric": name,
                        "value": float(values[i]),
                        "speed_m_s": float(impacts.speed_m_s[i]),
                        "location": matrix.location_names[int(impacts.location_index[i])],
                        **{key: np.asarray(value[i]).tolist() for key, value in per_impact.items()},
                    }
            print(
                f"{knots} knots, batch {batch_index + 1}/{batches}: {totals['designs']} designs, "
                f"{sum(c['nan'] for c in counts.values())} NaN, {sum(c['inf'] for c in counts.values())} inf, "
                f"{time.perf_counter() - start:.0f} s",
                flush=True,
            )
    payload = {
        "command": " ".join(["python", *sys.argv]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "seed": args.seed,
        "knot_counts": KNOT_COUNTS,
        "impact_distribution": IMPACTS.__dict__,
        **totals,
        "nan_total": sum(c["nan"] for c in counts.values()),
        "inf_total": sum(c["inf"] for c in counts.values()),
        "per_metric": counts,
        "first_non_finite": first_bad,
        "runtime_s": time.perf_counter() - start,
    }
    print(write("bench_nan_campaign", payload))


if __name__ == "__main__":
    main()
