"""The gap between helmetopt's and the paper's brain-strain reduction, quantified.

Reduction = 1 - liquid / mean of the four conventional helmets, per location at
9.3 m/s, averaged over all 8 locations and over the shell locations R, C, D, F, of
two strain measures: MPS95 (the paper's own measure, the 95th-percentile MPS of the
KTH FE brain, as the KTH-trained network of Zhan et al. 2021 estimates it from the
BATCH_SOLVER's record: helmetopt.metrics.strain) and DAMAGE (Gabler et al. 2019, an
MPS predictor). Three parts (docs/model.md section 12):

1. Decomposition. Today's model as of commit c2012db (neck at the CG, linear
   3.81 N m/rad neck, its own calibration), then the OC pivot and the corridor neck
   switched on in turn (each step recalibrated by Levenberg-Marquardt: eccentricity
   scale and shell spring to the CM normalisers), then, one at a time on the new model, the rebound (every
   pad's, the shell's and the facemask's return fraction at the low end of its prior:
   what rebound adds), the shell mass (the struck shell as 25 % of each helmet's
   published mass instead of 0.5 kg for all) and the facemask share (the facemask
   path removed).
2. Band. ``--draws`` (default 200) draws of the ASSUMED parameters from the prior
   ranges in the data files (uniform), each recalibrated; the neck's bending laws
   follow the OC offset through experiments/out/neck_fit.json (linear interpolation
   between the corridor fits); each draw's recalibration takes two Gauss-Newton
   steps with the nominal model's Jacobian from the nominal knobs. Median and
   5th-95th percentiles.
3. The same band for the expected-concussion reduction against the next best helmet
   (paper: at least 3/4) and the correlation order of alpha, omega and HIC15 with
   MPS95 and with DAMAGE over the 120 tests (paper: alpha > omega > HIC with MPS).

Nothing here is tuned to the paper's numbers. Writes experiments/out/strain_gap.md and
strain_gap.json. Run: python experiments/strain_gap.py [--draws N]  (about 15 minutes
for 200 draws on two quiet cores, 22 on a busy host)
"""

import argparse
import json
import sys
import time
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from calibrate_matrix import NAMES, TARGETS, calibrate, evaluate, with_knobs  # noqa: E402

import helmetopt  # noqa: E402,F401
from helmetopt.models.neck import NeckBendingLaw, SagittalNeck  # noqa: E402
from helmetopt.scenarios import CONVENTIONAL_HELMETS, HELMETS, helmet_pads, load_test_matrix  # noqa: E402
from helmetopt.scenarios.helmets import HELMET_MASS_KG  # noqa: E402
from helmetopt.scenarios.scoring import score_helmet  # noqa: E402

OUT = Path(__file__).parent / "out"
SHELL = ("C", "D", "F", "R")
PAPER = {"all": 27.6, "all_sd": 9.3, "shell": 35.7, "shell_sd": 8.3}
RISK_FUNCTIONS_COMPARED = ("rowson2012_rotational", "rowson_duma2013_combined")
LEGACY = {"eccentricity_scale": 0.7672, "shell_stiffness_N_m": 7.768e4, "neck_N_m_rad": 3.807, "neck_N_m_s_rad": 1.0}
"""Commit c2012db's calibrated neck, eccentricity scale and shell spring."""
SHELL_SHARE_OF_HELMET_MASS = 0.25
"""ASSUMED for the shell-mass feature: the struck shell as a quarter of the helmet."""


def _log(message: str) -> None:
    print(f"[strain_gap] {message}", file=sys.stderr, flush=True)


def unscaled(matrix):
    """The matrix with its eccentricities back at the data file's base values."""
    from calibrate_matrix import _data_scale

    return eqx.tree_at(lambda m: m.eccentricity_m, matrix, matrix.eccentricity_m / _data_scale())


def legacy_neck(matrix, oc_below_cg_m: float):
    """Commit c2012db's neck: linear, no hysteresis, the same in every direction."""
    law = NeckBendingLaw(LEGACY["neck_N_m_rad"], 0.0, LEGACY["neck_N_m_s_rad"], 1.0)
    head_neck = eqx.tree_at(lambda h: (h.sagittal, h.lateral), matrix.head_neck, (SagittalNeck(law, law), law))
    head_neck = eqx.tree_at(lambda h: h.oc_below_cg_m, head_neck, jnp.asarray(oc_below_cg_m))
    return eqx.tree_at(lambda m: m.head_neck, matrix, head_neck)


def helmet_matrix(matrix, name: str, shell_mass: bool):
    if not shell_mass:
        return matrix
    mass = SHELL_SHARE_OF_HELMET_MASS * HELMET_MASS_KG[name]
    return eqx.tree_at(lambda m: m.rig.shell_mass_kg, matrix, jnp.asarray(mass))


def helmet_pads_with(name, matrix, return_fraction: float | None):
    pads = helmet_pads(name, matrix)
    if return_fraction is None or not hasattr(pads, "return_fraction"):
        return pads
    return eqx.tree_at(lambda p: p.return_fraction, pads, jnp.full(matrix.num_tests, return_fraction))


def conventional_averages(metrics: dict) -> np.ndarray:
    """The four conventional helmets' grand averages of the three CM inputs."""
    return np.mean([[float(getattr(metrics[n], k).mean()) for k in NAMES] for n in CONVENTIONAL_HELMETS], axis=0)


class Variant(eqx.Module):
    """One model state: the unscaled matrix and the per-helmet switches."""

    matrix: object
    shell_mass: bool = eqx.field(static=True, default=False)
    pad_return: float | None = eqx.field(static=True, default=None)

    def metrics(self, matrix, name):
        m = helmet_matrix(matrix, name, self.shell_mass)
        return evaluate(m, helmet_pads_with(name, m, self.pad_return))

    def grand(self, matrix) -> np.ndarray:
        return conventional_averages({n: self.metrics(matrix, n) for n in CONVENTIONAL_HELMETS})


STRAIN_MEASURES = ("damage", "mps95")
"""Strain measures the kinematic metrics are correlated with (the paper's Fig. 14 uses MPS95)."""
KINEMATIC = ("peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15")


MEASURE_REDUCTION_KEYS = tuple(f"mps95_{group}{sd}_pct" for group in ("all", "shell") for sd in ("", "_sd"))
"""The MPS95 reductions (and their sd over locations) each summary carries. CSDM15's is
left out: the per-location ratio is undefined where the conventional helmets' CSDM15 is
0, as it is at a location in the legacy-model row (experiments/nfl_summary.py reports
CSDM15's means)."""


def _alpha_omega_hic(correlation: dict) -> bool:
    return bool(
        correlation["peak_angular_accel_rad_s2"] > correlation["peak_angular_velocity_rad_s"] > correlation["hic15"]
    )


def summarise(variant: Variant, knobs: dict) -> dict:
    """Reductions, expected concussions and correlations of a calibrated variant."""
    matrix = with_knobs(variant.matrix, *knobs.values())
    metrics = {name: variant.metrics(matrix, name) for name in HELMETS}
    speeds = np.asarray(matrix.speed_m_s)
    index = np.asarray(matrix.location_index)
    top = speeds == speeds.max()

    def reduction(locations, key="damage"):
        picks = [np.flatnonzero(top & (index == matrix.location_names.index(loc)))[0] for loc in locations]
        liquid = np.asarray(getattr(metrics["liquid"], key))[picks]
        conventional = np.mean([np.asarray(getattr(metrics[n], key))[picks] for n in CONVENTIONAL_HELMETS], axis=0)
        per_location = 100 * (1 - liquid / conventional)
        return float(per_location.mean()), float(per_location.std(ddof=1))

    expected = {}
    for risk in RISK_FUNCTIONS_COMPARED:
        counts = {n: float(score_helmet(metrics[n]).expected_concussions[risk].expected) for n in HELMETS}
        next_best = min(counts[n] for n in CONVENTIONAL_HELMETS)
        expected[risk] = {
            "liquid": counts["liquid"],
            "next_best": next_best,
            "reduction_pct": 100 * (1 - counts["liquid"] / next_best),
        }
    stacked = {
        k: np.concatenate([np.asarray(getattr(metrics[n], k)) for n in HELMETS]) for k in STRAIN_MEASURES + KINEMATIC
    }
    correlation = {
        measure: {k: float(np.corrcoef(stacked[k], stacked[measure])[0, 1]) for k in KINEMATIC}
        for measure in STRAIN_MEASURES
    }
    conventional = conventional_averages(metrics)
    all_mean, all_sd = reduction(matrix.location_names)
    shell_mean, shell_sd = reduction(SHELL)
    by_measure = {}
    for group, locations in (("all", matrix.location_names), ("shell", SHELL)):
        by_measure[f"mps95_{group}_pct"], by_measure[f"mps95_{group}_sd_pct"] = reduction(locations, "mps95")
    return {
        "all_pct": all_mean,
        "all_sd_pct": all_sd,
        "shell_pct": shell_mean,
        "shell_sd_pct": shell_sd,
        **by_measure,
        "mps95_out_of_distribution_tests": int(
            sum(np.sum(np.asarray(metrics[n].strain_out_of_distribution)) for n in HELMETS)
        ),
        "expected_concussions": expected,
        "correlation_with_damage": correlation["damage"],
        "correlation_with_mps95": correlation["mps95"],
        "order_alpha_omega_hic": _alpha_omega_hic(correlation["damage"]),
        "order_alpha_omega_hic_mps95": _alpha_omega_hic(correlation["mps95"]),
        "knobs": knobs,
        "conventional_grand_averages": conventional.tolist(),
    }


def calibrated(variant: Variant, iterations: int, start=None, jacobian=None) -> tuple[dict, list]:
    base = variant.matrix
    if start is not None:
        base = eqx.tree_at(lambda m: m.shell.stiffness_N_m, base, jnp.asarray(start["shell_stiffness_N_m"]))
    return calibrate(
        base,
        iterations,
        log=lambda line: None,
        grand=variant.grand,
        start_scale=None if start is None else start["eccentricity_scale"],
        jacobian=jacobian,
    )


def decomposition(base, iterations: int) -> tuple[list[dict], dict]:
    legacy_matrix = legacy_neck(base, 0.0)
    rows = []
    legacy_knobs = {
        "eccentricity_scale": LEGACY["eccentricity_scale"],
        "shell_stiffness_N_m": LEGACY["shell_stiffness_N_m"],
    }
    steps = [
        ("today's model (commit c2012db: neck at the CG, 3.81 N m/rad)", Variant(legacy_matrix), legacy_knobs),
        (
            "+ OC pivot (65 mm below the CG), recalibrated",
            Variant(legacy_neck(base, float(base.head_neck.oc_below_cg_m))),
            None,
        ),
        ("+ corridor neck (the new model), recalibrated", Variant(base), None),
        ("new model, rebound at the low end of its prior (return fractions 0.05)", None, None),
        ("new model, shell mass from each helmet's published mass", Variant(base, shell_mass=True), None),
        (
            "new model, no facemask share",
            Variant(eqx.tree_at(lambda m: m.facemask_fraction, base, jnp.zeros_like(base.facemask_fraction))),
            None,
        ),
    ]
    new_model, jacobian = None, None
    for label, variant, knobs in steps:
        if variant is None:
            low = eqx.tree_at(
                lambda m: (m.shell.return_fraction, m.facemask.return_fraction),
                base,
                (jnp.asarray(0.05), jnp.asarray(0.05)),
            )
            variant = Variant(low, pad_return=0.05)
        if knobs is None:
            knobs, history = calibrated(variant, iterations)
        row = {"feature": label, **summarise(variant, knobs)}
        if label.startswith("+ corridor"):
            new_model = row
            jacobian = np.asarray([h for h in history if "jacobian" in h][-1]["jacobian"])
        rows.append(row)
        _log(
            f"{label}: DAMAGE all {row['all_pct']:.1f} %, shell {row['shell_pct']:.1f} %; "
            f"MPS95 all {row['mps95_all_pct']:.1f} %, shell {row['mps95_shell_pct']:.1f} %"
        )
    return rows, new_model, jacobian


PRIORS = {
    "ram_mass_kg": (13.0, 16.0),
    "shell_mass_kg": (0.3, 0.7),
    "head_inertia_kg_m2": (0.018, 0.026),
    "oc_below_cg_m": (0.05, 0.08),
    "neck_shear_stiffness_N_m": (3.0e4, 1.0e5),
    "facemask_stiffness_N_m": (1.0e5, 4.0e5),
    "facemask_return_fraction": (0.1, 0.5),
    "shell_return_fraction": (0.3, 0.7),
    "facemask_fraction_factor": (0.5, 1.5),
    "engaged_area_m2": (6.0e-3, 1.0e-2),
    "eccentricity_factor_per_location": (0.5, 1.5),
}
"""Uniform prior ranges of the ASSUMED values (data files and docs/model.md); the
eccentricity factors are drawn per location, then the common scale is recalibrated."""


def neck_laws_at(offset: float, fits: list[dict]) -> SagittalNeck:
    offsets = np.array([row["oc_below_cg_m"] for row in fits])
    keys = ("stiffness_N_m_rad", "cubic_stiffness_N_m_rad3", "damping_N_m_s_rad", "return_fraction")

    def law(mode):
        return NeckBendingLaw(*[float(np.interp(offset, offsets, [row[mode][k] for row in fits])) for k in keys])

    return SagittalNeck(law("flexion"), law("extension"))


def draw(base, rng: np.random.Generator, fits: list[dict]) -> tuple[object, dict]:
    sample = {k: float(rng.uniform(*v)) for k, v in PRIORS.items() if k != "eccentricity_factor_per_location"}
    factors = rng.uniform(*PRIORS["eccentricity_factor_per_location"], size=len(base.location_names))
    sagittal = neck_laws_at(sample["oc_below_cg_m"], fits)
    lateral = NeckBendingLaw(
        *[
            0.5 * (getattr(sagittal.flexion, k) + getattr(sagittal.extension, k))
            for k in ("stiffness_N_m_rad", "cubic_stiffness_N_m_rad3", "damping_N_m_s_rad", "return_fraction")
        ]
    )
    index = np.asarray(base.location_index)
    m = eqx.tree_at(
        lambda m: (
            m.rig.ram_mass_kg,
            m.rig.shell_mass_kg,
            m.head_neck.head_inertia_kg_m2,
            m.head_neck.oc_below_cg_m,
            m.head_neck.shear_stiffness_N_m,
            m.head_neck.sagittal,
            m.head_neck.lateral,
            m.facemask.stiffness_N_m,
            m.facemask.return_fraction,
            m.shell.return_fraction,
            m.facemask_fraction,
            m.engaged_area_m2,
            m.eccentricity_m,
        ),
        base,
        (
            jnp.asarray(sample["ram_mass_kg"]),
            jnp.asarray(sample["shell_mass_kg"]),
            jnp.asarray(sample["head_inertia_kg_m2"]),
            jnp.asarray(sample["oc_below_cg_m"]),
            jnp.asarray(sample["neck_shear_stiffness_N_m"]),
            sagittal,
            lateral,
            jnp.asarray(sample["facemask_stiffness_N_m"]),
            jnp.asarray(sample["facemask_return_fraction"]),
            jnp.asarray(sample["shell_return_fraction"]),
            jnp.clip(base.facemask_fraction * sample["facemask_fraction_factor"], 0.0, 0.9),
            jnp.asarray(sample["engaged_area_m2"]),
            base.eccentricity_m * jnp.asarray(factors[index]),
        ),
    )
    sample["eccentricity_factors"] = factors.tolist()
    return m, sample


def band(base, draws: int, iterations: int, start: dict, jacobian, seed: int = 20261216) -> tuple[list, list]:
    fits = json.loads((OUT / "neck_fit.json").read_text())["fits"]
    rng = np.random.default_rng(seed)
    rows, samples = [], []
    began = time.perf_counter()
    for i in range(draws):
        matrix, sample = draw(base, rng, fits)
        variant = Variant(matrix)
        knobs, history = calibrated(variant, iterations, start, jacobian)
        rows.append({**summarise(variant, knobs), "calibration_log_residual": history[-1]["log_residual"]})
        samples.append(sample)
        if (i + 1) % 10 == 0 or i == 0:
            elapsed = time.perf_counter() - began
            _log(
                f"draw {i + 1}/{draws}: DAMAGE all {rows[-1]['all_pct']:.1f} %, shell {rows[-1]['shell_pct']:.1f} %; "
                f"MPS95 all {rows[-1]['mps95_all_pct']:.1f} %, shell {rows[-1]['mps95_shell_pct']:.1f} % "
                f"({elapsed:.0f} s, about {elapsed / (i + 1) * (draws - i - 1):.0f} s left)"
            )
    return rows, samples


def percentiles(values) -> dict:
    p5, p50, p95 = np.percentile(values, [5, 50, 95])
    return {"median": float(p50), "p5": float(p5), "p95": float(p95)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=200)
    parser.add_argument("--report-only", action="store_true", help="rewrite strain_gap.md from strain_gap.json")
    parser.add_argument(
        "--iterations", type=int, default=2, help="Gauss-Newton steps per draw, with the nominal model's Jacobian"
    )
    args = parser.parse_args()
    if args.report_only:
        result = json.loads((OUT / "strain_gap.json").read_text())
        (OUT / "strain_gap.md").write_text(render(result, result["nominal"]))
        return
    base = unscaled(load_test_matrix())
    _log("decomposition (each step recalibrated; first calls compile, about a minute)")
    rows, new_model, jacobian = decomposition(base, iterations=8)
    _log(f"band: {args.draws} draws")
    draws, samples = band(base, args.draws, args.iterations, new_model["knobs"], jacobian)

    def band_of(prefix: str) -> dict:
        out = {}
        for group in ("all", "shell"):
            stats = percentiles([d[f"{prefix}{group}_pct"] for d in draws])
            out[group] = {
                "reduction_median_pct": stats["median"],
                "reduction_p5_pct": stats["p5"],
                "reduction_p95_pct": stats["p95"],
                "paper_pct": PAPER[group],
                "paper_sd_pct": PAPER[f"{group}_sd"],
                "paper_inside_band": bool(stats["p5"] <= PAPER[group] <= stats["p95"]),
                "nominal_pct": new_model[f"{prefix}{group}_pct"],
            }
        return out

    groups = band_of("")
    expected = {
        risk: percentiles([d["expected_concussions"][risk]["reduction_pct"] for d in draws])
        for risk in RISK_FUNCTIONS_COMPARED
    }
    order_share = float(np.mean([d["order_alpha_omega_hic"] for d in draws]))
    result = {
        **groups,
        "mps95": band_of("mps95_"),
        "draws": len(draws),
        "priors": {k: list(v) for k, v in PRIORS.items()},
        "nominal": new_model,
        "decomposition": [
            {
                "feature": r["feature"],
                "all_pct": r["all_pct"],
                "shell_pct": r["shell_pct"],
                "all_sd_pct": r["all_sd_pct"],
                "shell_sd_pct": r["shell_sd_pct"],
                "knobs": r["knobs"],
                "expected_concussions": r["expected_concussions"],
                "correlation_with_damage": r["correlation_with_damage"],
                "correlation_with_mps95": r["correlation_with_mps95"],
                "mps95_out_of_distribution_tests": r["mps95_out_of_distribution_tests"],
                **{k: r[k] for k in MEASURE_REDUCTION_KEYS},
            }
            for r in rows
        ],
        "expected_concussion_reduction_vs_next_best_pct": expected,
        "paper_expected_concussion_reduction_pct": 75.0,
        "share_of_draws_with_order_alpha_omega_hic": order_share,
        "share_of_draws_with_order_alpha_omega_hic_mps95": float(
            np.mean([d["order_alpha_omega_hic_mps95"] for d in draws])
        ),
        "per_draw": [
            {
                "sample": s,
                "all_pct": d["all_pct"],
                "shell_pct": d["shell_pct"],
                **{k: d[k] for k in MEASURE_REDUCTION_KEYS},
                "mps95_out_of_distribution_tests": d["mps95_out_of_distribution_tests"],
                "correlation_with_mps95": d["correlation_with_mps95"],
                "knobs": d["knobs"],
                "calibration_log_residual": d["calibration_log_residual"],
            }
            for s, d in zip(samples, draws)
        ],
    }
    OUT.mkdir(exist_ok=True)
    (OUT / "strain_gap.json").write_text(json.dumps(result, indent=2) + "\n")
    (OUT / "strain_gap.md").write_text(render(result, new_model))
    print(json.dumps({k: result[k] for k in ("all", "shell", "mps95", "draws")}, indent=2))


def rank_correlations(per_draw: list[dict], prefix: str = "") -> dict[str, tuple[float, float]]:
    """Spearman correlation of each sampled value with the draws' two reductions
    (DAMAGE's; ``prefix`` "mps95_" for MPS95's)."""

    def rank(values):
        return np.argsort(np.argsort(np.asarray(values)))

    outcomes = [rank([d[f"{prefix}{group}_pct"] for d in per_draw]) for group in ("all", "shell")]
    columns = {k: [d["sample"][k] for d in per_draw] for k in per_draw[0]["sample"] if k != "eccentricity_factors"}
    out = {}
    for name, values in columns.items():
        out[name] = tuple(float(np.corrcoef(rank(values), outcome)[0, 1]) for outcome in outcomes)
    return out


MEASURES = (("DAMAGE", ""), ("MPS95", "mps95_"))
"""The strain measures whose reductions the report tabulates, and their keys' prefixes."""


def _order(correlation: dict) -> str:
    return " > ".join(f"{k} {v:.2f}" for k, v in sorted(correlation.items(), key=lambda kv: -kv[1]))


def _verdict(measure: str, band: dict) -> str:
    inside = [g for g in ("all", "shell") if band[g]["paper_inside_band"]]
    if inside:
        return f"{measure}: the paper's reduction lies inside the band for: " + ", ".join(inside) + "."
    return (
        f"{measure}: the paper's reductions (27.6 % and 35.7 %) lie outside the band: over the whole prior, this "
        "planar model does not reproduce them. No knob was tuned towards them."
    )


def render(r: dict, new_model: dict) -> str:
    bands = {"DAMAGE": {g: r[g] for g in ("all", "shell")}, "MPS95": r["mps95"]}
    lines = [
        "# The strain-reduction gap (experiments/strain_gap.py)",
        "",
        "Reduction of the liquid helmet against the mean of the four conventional helmets at 9.3 m/s (mean "
        "+- sd over locations) of two strain measures: MPS95, the KTH-trained strain network's "
        "estimate of the paper's own measure (Zhan et al. 2021; helmetopt.metrics.strain, fed the "
        "BATCH_SOLVER's 30 ms record at 10 kHz in J211 head axes), and DAMAGE (Gabler et al. 2019, an MPS "
        "predictor). The paper's figure is the 95th-percentile MPS of the KTH FE brain (27.6 % +- 9.3 over "
        "all 8 locations, 35.7 % +- 8.3 over the shell locations). The network is fed planar kinematics "
        "that lie outside its training spread (see the flag counts), so its MPS95 is an extrapolation.",
        "",
        "## Decomposition (each row recalibrated unless it is today's model)",
        "",
        "| model | DAMAGE, all 8 | DAMAGE, shell R, C, D, F | MPS95, all 8 | MPS95, shell | MPS95 flagged (of 120) |",
        "|---|---|---|---|---|---|",
    ]
    for row in r["decomposition"]:
        cells = [
            f"{row[f'{p}{g}_pct']:.1f} % +- {row[f'{p}{g}_sd_pct']:.1f}" for _, p in MEASURES for g in ("all", "shell")
        ]
        lines.append(f"| {row['feature']} | " + " | ".join(cells) + f" | {row['mps95_out_of_distribution_tests']} |")
    lines += [
        "",
        f"## Band over the ASSUMED priors ({r['draws']} draws, each recalibrated)",
        "",
        "| measure | group | nominal | median | 5th-95th percentile | paper (MPS95) | paper inside the band |",
        "|---|---|---|---|---|---|---|",
    ]
    for measure, band in bands.items():
        for group in ("all", "shell"):
            g = band[group]
            lines.append(
                f"| {measure} | {group} | {g['nominal_pct']:.1f} % | {g['reduction_median_pct']:.1f} % | "
                f"{g['reduction_p5_pct']:.1f} to {g['reduction_p95_pct']:.1f} % | {g['paper_pct']} +- "
                f"{g['paper_sd_pct']} % | {'yes' if g['paper_inside_band'] else 'no'} |"
            )
    flagged = np.percentile([d["mps95_out_of_distribution_tests"] for d in r["per_draw"]], [5, 50, 95])
    lines += [
        "",
        f"MPS95 out-of-distribution flags per draw (of 120 tests): {flagged[0]:.0f} / {flagged[1]:.0f} / "
        f"{flagged[2]:.0f} (5th / 50th / 95th percentile); nominal {new_model['mps95_out_of_distribution_tests']}.",
        "",
        "## Expected concussions and correlations",
        "",
        "| quantity | paper | helmetopt band (median, 5th-95th) |",
        "|---|---|---|",
    ]
    for risk, stats in r["expected_concussion_reduction_vs_next_best_pct"].items():
        lines.append(
            f"| expected-concussion reduction vs next best, {risk} | >= 75 % | {stats['median']:.1f} % "
            f"({stats['p5']:.1f} to {stats['p95']:.1f}) |"
        )
    for measure, key, share in (
        ("MPS95", "correlation_with_mps95", "share_of_draws_with_order_alpha_omega_hic_mps95"),
        ("DAMAGE", "correlation_with_damage", "share_of_draws_with_order_alpha_omega_hic"),
    ):
        lines.append(
            f"| correlation with {measure} (Pearson r, 120 tests) | alpha > omega > HIC (with MPS) | nominal: "
            f"{_order(new_model[key])}; order alpha > omega > HIC in {100 * r[share]:.0f} % of draws |"
        )
    for measure, prefix in MEASURES[:2]:
        lines += [
            "",
            f"## What moves the {measure} band (Spearman rank correlation with the draw's reduction)",
            "",
            "| ASSUMED value | all | shell |",
            "|---|---|---|",
        ]
        for name, (all_rho, shell_rho) in rank_correlations(r["per_draw"], prefix).items():
            lines.append(f"| {name} | {all_rho:+.2f} | {shell_rho:+.2f} |")
    residual = np.percentile([np.max(np.abs(d["calibration_log_residual"])) for d in r["per_draw"]], [5, 50, 95])
    lines += [
        "",
        f"Calibration per draw: worst |log residual| over the three normalisers {residual[0]:.2f} / "
        f"{residual[1]:.2f} / {residual[2]:.2f} (5th / 50th / 95th percentile); the nominal model's is "
        f"{np.max(np.abs(np.log(np.asarray(new_model['conventional_grand_averages']) / TARGETS))):.2f}: "
        "no draw meets the normalisers, as no setting of the nominal model does.",
        "",
        "## Verdict",
        "",
        _verdict("MPS95", r["mps95"]),
        "",
        _verdict("DAMAGE", bands["DAMAGE"]),
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
