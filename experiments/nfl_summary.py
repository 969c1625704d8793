"""Five helmets over the 24-test NFL matrix and the pad drop test: plots and a summary
table of our numbers next to the paper's (docs/model.md section 8).

Writes to experiments/out/: nfl_summary.md, nfl_results.json and the figures
fig02_locations.png, fig07_drop_force_displacement.png, fig08_pad_force_laws.png,
fig10_time_histories.png, fig11_kinematics_by_location.png,
fig12_strain_proxies_by_location.png, fig13_expected_concussions.png,
fig14_metric_correlations.png. The paper's figures are FE results; the numbering says
which of its figures each plot stands next to (by content), not a copy of them.
Strain: MPS95 (and CSDM15) from the KTH-trained network (helmetopt.metrics.strain),
beside DAMAGE and THIM's displacement; fig12 and fig14 show MPS95 and DAMAGE.
Run: python experiments/nfl_summary.py   (about three minutes on two cores)

``--model 3d``: the same helmets, table and correlations on the 3-D impactor
(helmetopt.scenarios.impactor3d, docs/model.md section 16; ``SOLVER_3D``, every value
at its nominal, nothing tuned), written with a ``_3d`` suffix (nfl_summary_3d.md,
nfl_results_3d.json, fig10-fig14 ``*_3d.png``); the drop test (fig07, fig08, the drop
rows) is the pads' own, the same in both models, so it is left to the planar run.
Run: python experiments/nfl_summary.py --model 3d   (five compiles of ~1-2 min each on
a busy host)
"""

import argparse
import json
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import helmetopt  # noqa: E402,F401
from helmetopt.metrics.risk import RISK_FUNCTIONS  # noqa: E402
from helmetopt.scenarios import (  # noqa: E402
    CONVENTIONAL_HELMETS,
    HELMETS,
    evaluate_matrix,
    helmet_pads,
    load_test_matrix,
    pad_for_test,
    score_helmet,
    simulate_impact,
)
from helmetopt.scenarios.matrix import impactor_for_test  # noqa: E402
from helmetopt.scenarios.pad_drop import (  # noqa: E402
    DROP_PIECE_STROKE_M,
    DROP_SPEEDS_M_S,
    constant_force_level_N,
    drop_pad,
    pad_drop_restitution,
    pad_piece_drop,
)

OUT = Path(__file__).parent / "out"
SHELL = ("C", "D", "F", "R")
KINEMATIC = ("peak_angular_accel_rad_s2", "peak_angular_velocity_rad_s", "hic15")
PROXIES = ("mps95", "damage", "max_relative_displacement_m")
"""Strain measures: the KTH-trained network's MPS95 (the paper's measure, estimated), DAMAGE and THIM's
displacement (stand-ins). CSDM15 is reported as means: a per-location reduction is undefined where
the conventional helmets' CSDM15 is 0 (it is at a location in experiments/strain_gap.py's
legacy-model row)."""


def evaluate_all(matrix):
    """Per helmet: its MatrixMetrics and the same as a dict of numpy arrays."""
    evaluate = eqx.filter_jit(evaluate_matrix)
    metrics = {name: evaluate(matrix, helmet_pads(name, matrix)) for name in HELMETS}
    return metrics, _as_arrays(metrics)


def _as_arrays(metrics):
    return {name: {k: np.asarray(v) for k, v in vars(m).items()} for name, m in metrics.items()}


def evaluate_all3d(matrix):
    """:func:`evaluate_all` by the 3-D impactor (each helmet's shell and liner, its
    per-test pads on the liner's elements), and each helmet's scored J211 records."""
    from helmetopt.scenarios.impactor3d_build import impactors3d_for_matrix
    from helmetopt.scenarios.impactor3d_score import SOLVER_3D, score_impacts3d

    evaluate = eqx.filter_jit(score_impacts3d)
    metrics, kinematics = {}, {}
    for name in HELMETS:
        _log(f"3-D model: {name}")
        metrics[name], kinematics[name] = evaluate(impactors3d_for_matrix(matrix, name), matrix.speed_m_s, SOLVER_3D)
    return metrics, _as_arrays(metrics), kinematics


def fig02_locations(matrix):
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.add_patch(plt.Circle((0, 0), 1.0, fill=False))
    seen: dict[float, int] = {}
    for name, angle in zip(matrix.location_names, np.asarray(matrix.impact_azimuth_rad)[::3]):
        # The ram arrives from outside the head, heading in the azimuth's direction.
        x, y = -np.cos(angle), -np.sin(angle)
        stack = seen[float(angle)] = seen.get(float(angle), -1) + 1  # labels of shared lines stack
        ax.annotate(
            name,
            xy=(x, y),
            xytext=((1.5 + 0.3 * stack) * x, (1.5 + 0.3 * stack) * y + 0.15 * stack),
            arrowprops={"arrowstyle": "->"},
            ha="center",
        )
    ax.set_xlim(-2, 2), ax.set_ylim(-2, 2), ax.set_aspect("equal")
    ax.set_title("Impact lines, top view, face towards -x (assumed; see data file)", fontsize=9)
    fig.savefig(OUT / "fig02_locations.png", dpi=120), plt.close(fig)


def fig07_08_drop():
    simulate = eqx.filter_jit(lambda impact, v: impact.simulate(v))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    peaks = {}
    for name in HELMETS:
        impact = pad_piece_drop(drop_pad(name))
        peaks[name] = []
        for ax, speed in zip(axes, DROP_SPEEDS_M_S):
            trajectory = simulate(impact, jnp.asarray(speed))
            ax.plot(1e3 * np.asarray(trajectory.stroke_m), np.asarray(trajectory.force_N) / 1e3, label=name)
            peaks[name].append(float(np.max(trajectory.force_N)) / constant_force_level_N(speed))
    for ax, speed in zip(axes, DROP_SPEEDS_M_S):
        ax.axhline(constant_force_level_N(speed) / 1e3, color="k", ls=":", label="constant force")
        ax.set_title(f"{speed} m/s"), ax.set_xlabel("displacement [mm]")
    axes[0].set_ylabel("force [kN]"), axes[0].legend()
    fig.suptitle("Drop test: 5 kg mass, pad piece 60 x 60 mm (assumed), rigid plate")
    fig.savefig(OUT / "fig07_drop_force_displacement.png", dpi=120), plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    strokes = jnp.linspace(0.0, DROP_PIECE_STROKE_M, 300)
    for name in CONVENTIONAL_HELMETS:
        pad = drop_pad(name)
        ax.plot(1e3 * strokes, jax.vmap(lambda s: pad.force_N(s, 4.0))(strokes) / 1e3, label=name)
    ax.set_xlabel("stroke [mm]"), ax.set_ylabel("force at 4 m/s stroke rate [kN]"), ax.legend()
    ax.set_title("Pad force laws (drop-test piece)")
    fig.savefig(OUT / "fig08_pad_force_laws.png", dpi=120), plt.close(fig)
    return peaks


def fig10_time_histories(matrix):
    index = matrix.location_names.index("F") * 3 + 2
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for name in HELMETS:
        pad = pad_for_test(helmet_pads(name, matrix), index)
        trajectory = simulate_impact(impactor_for_test(matrix, index, pad), matrix.speed_m_s[index])
        t = 1e3 * np.asarray(trajectory.time_s)
        axes[0].plot(t, -np.asarray(trajectory.head_accel_m_s2) / 9.80665, label=name)
        axes[1].plot(t, np.asarray(trajectory.angular_velocity_rad_s), label=name)
        axes[2].plot(t, 1e3 * np.asarray(trajectory.relative_displacement_m), label=name)
    for ax, label in zip(
        axes, ["head CG acceleration [g]", "angular velocity [rad/s]", "THIM brain-skull displacement [mm]"]
    ):
        ax.set_xlabel("time [ms]"), ax.set_ylabel(label)
    axes[0].legend(), fig.suptitle("Front (F) at 9.3 m/s")
    fig.savefig(OUT / "fig10_time_histories.png", dpi=120), plt.close(fig)


def fig10_time_histories3d(matrix, kinematics):
    """fig10's test (F at 9.3 m/s) from the 3-D model's scored records: resultant
    linear acceleration and angular velocity, and the angular velocity's J211 axes."""
    index = matrix.location_names.index("F") * 3 + 2
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for name in HELMETS:
        k = kinematics[name]
        t = 1e3 * np.asarray(k.time_s)[index]
        axes[0].plot(t, np.linalg.norm(np.asarray(k.linear_accel_g)[index], axis=-1), label=name)
        omega = np.asarray(k.angular_velocity_rad_s)[index]
        axes[1].plot(t, np.linalg.norm(omega, axis=-1), label=name)
        axes[2].plot(t, omega[:, 1], label=name)
    labels = ["resultant head CG acceleration [g]", "resultant angular velocity [rad/s]", "J211 y omega [rad/s]"]
    for ax, label in zip(axes, labels):
        ax.set_xlabel("time [ms]"), ax.set_ylabel(label)
    axes[0].legend(), fig.suptitle("Front (F) at 9.3 m/s, 3-D model")
    fig.savefig(OUT / "fig10_time_histories_3d.png", dpi=120), plt.close(fig)


def _bars(ax, results, matrix, key, scale=1.0):
    width = 0.16
    x = np.arange(len(matrix.location_names))
    for k, name in enumerate(HELMETS):
        ax.bar(x + (k - 2) * width, scale * results[name][key][2::3], width, label=name)
    ax.set_xticks(x, matrix.location_names)


def fig11_12_by_location(results, matrix, suffix=""):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, key in zip(axes, KINEMATIC):
        _bars(ax, results, matrix, key)
        ax.set_title(f"{key} at 9.3 m/s")
    axes[0].legend()
    fig.savefig(OUT / f"fig11_kinematics_by_location{suffix}.png", dpi=120), plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4))
    _bars(axes[0], results, matrix, "mps95")
    _bars(axes[1], results, matrix, "damage")
    _bars(axes[2], results, matrix, "max_relative_displacement_m", 1e3)
    axes[0].set_title("MPS95 (KTH-trained network) at 9.3 m/s", fontsize=9)
    axes[1].set_title("DAMAGE (MPS predictor) at 9.3 m/s", fontsize=9)
    axes[2].set_title("THIM max displacement [mm] at 9.3 m/s", fontsize=9)
    axes[0].legend()
    fig.savefig(OUT / f"fig12_strain_proxies_by_location{suffix}.png", dpi=120), plt.close(fig)


def fig13_expected(scores, suffix=""):
    fig, ax = plt.subplots(figsize=(12, 4))
    width = 0.16
    x = np.arange(len(RISK_FUNCTIONS))
    for k, name in enumerate(HELMETS):
        values = [float(scores[name].expected_concussions[f].expected) for f in RISK_FUNCTIONS]
        ax.bar(x + (k - 2) * width, values, width, label=name)
    ax.set_xticks(x, list(RISK_FUNCTIONS), rotation=20, fontsize=7), ax.set_ylabel("expected concussions / 24 tests")
    ax.legend(), fig.tight_layout()
    fig.savefig(OUT / f"fig13_expected_concussions{suffix}.png", dpi=120), plt.close(fig)


def correlations(results):
    stacked = {key: np.concatenate([results[n][key] for n in HELMETS]) for key in KINEMATIC + PROXIES}
    return {p: {k: float(np.corrcoef(stacked[k], stacked[p])[0, 1]) for k in KINEMATIC} for p in PROXIES}, stacked


def fig14_correlations(stacked, corr, suffix=""):
    fig, axes = plt.subplots(2, 3, figsize=(14, 8), constrained_layout=True)
    for row, (proxy, label) in zip(axes, (("mps95", "MPS95"), ("damage", "DAMAGE"))):
        for ax, key in zip(row, KINEMATIC):
            ax.scatter(stacked[key], stacked[proxy], s=8)
            ax.set_xlabel(key), ax.set_ylabel(label), ax.set_title(f"r = {corr[proxy][key]:.2f}")
    fig.savefig(OUT / f"fig14_metric_correlations{suffix}.png", dpi=120), plt.close(fig)


def reduction_at_top_speed(results, matrix, key, locations):
    """Per location at 9.3 m/s: 1 - liquid / mean of the four conventional helmets."""
    picks = [matrix.location_names.index(loc) * 3 + 2 for loc in locations]
    conventional = np.mean([results[n][key][picks] for n in CONVENTIONAL_HELMETS], axis=0)
    reduction = 100 * (1 - results["liquid"][key][picks] / conventional)
    return float(reduction.mean()), float(reduction.std(ddof=1))


def lowest_count(results, key):
    values = np.stack([results[n][key] for n in HELMETS])
    return int(np.sum(np.argmin(values, axis=0) == HELMETS.index("liquid")))


WHY_OURS_DIFFER = """\
- **Strain reduction is far smaller than the paper's**, and the Hybrid III head-neck
  (docs/model.md section 12: OC joint fitted to the 49 CFR 572.33 corridors, OC below
  the CG) did not close the gap: `experiments/out/strain_gap.md` decomposes it feature
  by feature and gives the band over every assumed prior. In this planar model the
  head's rotation is driven by the impulse the ram hands over, through two lever arms
  (the impact line's eccentricity and the neck's pull at the OC), and that impulse is
  fixed by momentum exchange (ram, shell, head, carriage), not by the shape of the
  force. The neck's shear force follows the head's displacement, which is also set by
  the impulse. A constant-force pad lowers the peaks (HIC15 above all) but barely the
  angular velocity that DAMAGE follows. THIM's displacement is likewise bounded below by
  the momentum the brain loses (M_b v0 / (c1 + c2), docs/model.md section 2.1). The
  KTH-trained network's MPS95, the paper's own measure, falls only a little more than
  DAMAGE (table above): the paper's FE brain was driven by the FE helmets' full 3-D
  kinematics, while the network here sees the planar model's single-axis rotation,
  partly outside the spread it was trained on (the flag counts above).
- **Expected concussions.** The pads are calibrated only to the drop-test findings (no
  published curves) and share one engaged area, so the conventional helmets'
  differences are ours, not the real helmets'. Risk functions of rotation saturate where
  the model's rotation runs above the normalisers (next point).
- **Calibration misses.** The neck is fixed by its certification corridors; the two
  remaining knobs (eccentricity scale, shell spring) cannot bring the conventional
  helmets' rotation down to the paper's normalisers without losing HIC15 (residuals in
  `experiments/out/calibration.json`), so the Combined Metric of the conventional
  helmets sits away from 3. Reported, not hidden by re-opening the neck.
- **Rebound.** The restitution row is a model output of assumed unloading branches
  (return fractions tagged ASSUMED in the pad docstrings); the liquid damper returns
  nothing itself.
"""


PROXY_LABELS = {"mps95": "MPS95", "damage": "DAMAGE", "max_relative_displacement_m": "THIM"}


def _reduction_cell(reduction: dict) -> str:
    return "; ".join(f"{PROXY_LABELS[k]} {reduction[k][0]:.1f}% +- {reduction[k][1]:.1f}" for k in PROXIES)


def out_of_distribution_line(results) -> str:
    flagged = {n: int(np.sum(results[n]["strain_out_of_distribution"])) for n in HELMETS}
    worst = max(float(np.max(results[n]["strain_max_abs_feature_z"])) for n in HELMETS)
    return (
        f"MPS95 and CSDM15 are extrapolations here: {sum(flagged.values())} of the 120 records are flagged out of "
        f"the network's training spread (a feature's |z| > 10; largest |z| {worst:.1f}; per helmet "
        + ", ".join(f"{n} {flagged[n]}" for n in HELMETS)
        + ")."
    )


PLANAR_INTRO = """\
Our numbers come from a planar reduced-order model (helmetopt.scenarios.impactor) with
assumed, calibrated geometry; the paper's from LS-DYNA FE helmets and the KTH brain model.
MPS95 and CSDM15 here are the KTH-trained strain network's estimate (Zhan et al. 2021,
helmetopt.metrics.strain) of the paper's measure, fed the planar model's rotation in SAE J211
head axes, 30 ms from first contact at 10 kHz (the BATCH_SOLVER's record; conventions and how
MPS95 moves under others: experiments/out/strain_conventions.md); DAMAGE (Gabler et al. 2019,
an MPS predictor) and THIM's brain-skull displacement are reported beside them. Reduction =
1 - liquid / mean of the four conventional helmets, per location at 9.3 m/s, mean +- sd over
locations."""

INTRO_3D = """\
Our numbers come from the 3-D impactor (helmetopt.scenarios.impactor3d, docs/model.md
section 16: head, neck, shell, carriage and ram as rigid bodies, a liner of 25 pad elements;
every assumed value at its nominal, nothing tuned; adaptive Tsit5, SOLVER_3D); the paper's
from LS-DYNA FE helmets and the KTH brain model. MPS95 and CSDM15 are the KTH-trained
network's estimate from the 3-D record's three rotation axes (SAE J211 head axes, 30 ms at
10 kHz); DAMAGE on the three axes; THIM's displacement is the length of its 3-D brain-skull
offset; HIC15 on the resultant acceleration, alpha and omega the resultants' peaks.
Reduction = 1 - liquid / mean of the four conventional helmets, per location at 9.3 m/s,
mean +- sd over locations. The drop-test rows are the pads' own (the planar run's
nfl_summary.md)."""


def summary_markdown(results, scores, matrix, drop_peaks, corr, restitution, model="planar") -> str:
    """The summary table; ``drop_peaks`` and ``restitution`` None leave out the drop rows."""
    all_red = {k: reduction_at_top_speed(results, matrix, k, matrix.location_names) for k in PROXIES}
    shell_red = {k: reduction_at_top_speed(results, matrix, k, SHELL) for k in PROXIES}
    cm = {n: float(scores[n].combined_metric) for n in HELMETS}
    title = "# NFL linear-impactor test: helmetopt vs the paper" + ("" if model == "planar" else " (3-D model)")
    intro = PLANAR_INTRO if model == "planar" else INTRO_3D
    lines = [
        title,
        "",
        intro + " " + out_of_distribution_line(results),
        "",
        "| quantity | paper | helmetopt |",
        "|---|---|---|",
        "| strain reduction at 9.3 m/s, all 8 locations | 27.6% +- 9.3 (95th-pct MPS) | "
        + _reduction_cell(all_red)
        + " |",
        "| strain reduction at 9.3 m/s, shell R, C, D, F | 35.7% +- 8.3 | " + _reduction_cell(shell_red) + " |",
        "| CM ranking (low = better) | fluid lowest | "
        + " < ".join(f"{n} {cm[n]:.2f}" for n in sorted(cm, key=cm.get))
        + " |",
    ]
    csdm = {n: float(results[n]["csdm15"][2::3].mean()) for n in HELMETS}
    lines.append(
        "| mean CSDM15 at 9.3 m/s, 8 locations | not reported | "
        + " < ".join(f"{n} {csdm[n]:.3f}" for n in sorted(csdm, key=csdm.get))
        + " |"
    )
    for f in RISK_FUNCTIONS:
        e = {n: float(scores[n].expected_concussions[f].expected) for n in HELMETS}
        lines.append(
            f"| expected concussions, {f} | fluid < 1, beam 2nd, foam worst | "
            + " < ".join(f"{n} {e[n]:.2f}" for n in sorted(e, key=e.get))
            + " |"
        )
    for key in ("peak_angular_velocity_rad_s", "peak_angular_accel_rad_s2", "hic15", "mps95", "damage"):
        lines.append(f"| liquid lowest of 5, {key} | nearly all of 24 | {lowest_count(results, key)} of 24 |")
    for p in PROXIES:
        order = sorted(corr[p], key=corr[p].get, reverse=True)
        lines.append(
            f"| correlation with {p} (Pearson r, 120 tests) | alpha > omega > HIC (with MPS) | "
            + " > ".join(f"{k} {corr[p][k]:.2f}" for k in order)
            + " |"
        )
    if drop_peaks is not None:
        lines.append(
            "| drop test: peak / constant-force level at 3.2, 4.2, 5.5 m/s | all well above 1, air highest | "
            + "; ".join(f"{n} " + "/".join(f"{v:.2f}" for v in drop_peaks[n]) for n in HELMETS)
            + " |"
        )
        lines.append(
            "| drop test: coefficient of restitution at 3.2, 4.2, 5.5 m/s | not reported | "
            + "; ".join(f"{n} " + "/".join(f"{v:.2f}" for v in restitution[n]) for n in HELMETS)
            + " |"
        )
    if model != "planar":
        return "\n".join(lines) + "\n"
    lines += ["", "## Why ours differ", "", WHY_OURS_DIFFER]
    return "\n".join(lines) + "\n"


def _log(message: str) -> None:
    print(f"[nfl_summary] {message}", file=sys.stderr, flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=("planar", "3d"), default="planar", help="impactor model")
    args = parser.parse_args(argv)
    OUT.mkdir(exist_ok=True)
    matrix = load_test_matrix()
    suffix = "" if args.model == "planar" else "_3d"
    _log("evaluating five helmets over the 24 tests (compiles each pad law on the first run)")
    if args.model == "planar":
        metrics, results = evaluate_all(matrix)
    else:
        metrics, results, kinematics = evaluate_all3d(matrix)
    scores = {name: score_helmet(m) for name, m in metrics.items()}
    drop_peaks = restitution = None
    if args.model == "planar":
        fig02_locations(matrix)
        _log("pad drop tests (peaks and restitution)")
        drop_peaks = fig07_08_drop()
        restitution = pad_drop_restitution()
        _log("time histories (adaptive solver)")
        fig10_time_histories(matrix)
    else:
        fig10_time_histories3d(matrix, kinematics)
    fig11_12_by_location(results, matrix, suffix)
    fig13_expected(scores, suffix)
    corr, stacked = correlations(results)
    fig14_correlations(stacked, corr, suffix)
    summary = OUT / f"nfl_summary{suffix}.md"
    summary.write_text(summary_markdown(results, scores, matrix, drop_peaks, corr, restitution, args.model))
    dump = {n: {k: v.tolist() for k, v in r.items()} for n, r in results.items()}
    dump["combined_metric"] = {n: float(scores[n].combined_metric) for n in HELMETS}
    if restitution is not None:
        dump["drop_restitution"] = {n: list(v) for n, v in restitution.items()}
    dump["correlation"] = corr
    (OUT / f"nfl_results{suffix}.json").write_text(json.dumps(dump))
    print(summary.read_text())


if __name__ == "__main__":
    main()
