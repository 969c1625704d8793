"""Reproduce the paper's Fig. 6 a-f and test its claim 1 (the optimal force is ~constant).

Solves the ``wellposed`` force OCP for the paper's cases (both objectives), compares each
optimum with the constant force M v0^2/(2D) held until the head stops, tabulates the
energy partition next to the paper's, and sweeps c1 and k1 to show when constant force
is near-optimal. Writes experiments/out/ocp_fig6.png and experiments/out/ocp_summary.md
(reading benchmarks/out/bench_ocp.json, if present, for the JAX-vs-CasADi and ``paper``
formulation lines).

Run: python experiments/ocp_fig6.py  (then ``--bench-only`` appends the benchmark lines
to the summary if the benchmark finished later)
"""

import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import helmetopt  # noqa: E402, F401  (float64)
from helmetopt.constants import PAPER_SPEEDS_M_S  # noqa: E402
from helmetopt.models.head import CALIBRATED_C1_N_S_M, CALIBRATED_K1_N_M, THIM  # noqa: E402
from helmetopt.optimize.ocp import PAPER_STROKES_M, ForceOCP, ImpactCase, paper_cases  # noqa: E402
from helmetopt.optimize.ocp_variants import Delta, Elastic  # noqa: E402
from helmetopt.optimize.zoh import constant_force_partition  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "experiments" / "out"
BENCH = ROOT / "benchmarks" / "out" / "bench_ocp.json"
PAPER_PARTITION = {"force": (96.24, 1.90), "brain_dampers": (3.42, 1.67), "residual": (0.34, 0.23)}
SWEEP_FACTORS = (0.25, 1.0, 4.0)
SWEEP_CASE = (7.4, 0.05)
LABELS = [f"{d} {v} m/s {int(s * 1e3)} mm" for d in ("ap", "lr") for s in PAPER_STROKES_M for v in PAPER_SPEEDS_M_S]


def _take(tree, i):
    return jax.tree.map(lambda leaf: leaf[i], tree)


def _along(states, quantity):
    """A head quantity at each state (the head's methods, not its state layout)."""
    return np.asarray(jax.vmap(quantity)(states))


def _gap_pct(solution, i):
    return 100 * (float(solution.constant_force_objective_m[i]) / float(solution.objective_m[i]) - 1)


def plot(cases, elastic, delta, constant):
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    # The delta optima stop the head late (t_f up to ~35 ms): the axis follows the data.
    horizon_ms = 5 * np.ceil(1e3 * max(float(jnp.max(s.final_time_s[:6])) for s in (elastic, delta)) / 5)
    for panel, stroke in zip(axes[0, :2], PAPER_STROKES_M):
        for j, speed in enumerate(PAPER_SPEEDS_M_S):
            i = PAPER_STROKES_M.index(stroke) * 3 + j
            colour = f"C{j}"
            for solution, style, name in ((elastic, "-", "elastic opt."), (delta, "--", "delta opt.")):
                s = _take(solution, i)
                # The last force repeated at t_f, so that the last interval is drawn too.
                panel.step(
                    1e3 * s.time_s,
                    1e-3 * jnp.append(s.force_N, s.force_N[-1]),
                    style,
                    where="post",
                    color=colour,
                    label=f"{speed} m/s {name}",
                )
            panel.hlines(
                1e-3 * float(cases.constant_force_N[i]),
                0,
                1e3 * float(cases.stopping_time_s[i]),
                colors=colour,
                linestyles=":",
            )
        panel.set(
            title=f"({'ab'[PAPER_STROKES_M.index(stroke)]}) optimal force, D = {int(stroke * 1e3)} mm "
            "(dotted: M v0^2/2D)",
            xlabel="t [ms]",
            ylabel="F [kN]",
            xlim=(0, horizon_ms),
        )
        panel.legend(fontsize=7)
    levels = np.array([float(jnp.mean(elastic.force_N[i])) for i in range(6)]).reshape(2, 3)
    speeds = np.linspace(4, 10, 50)
    mass = float(cases.head.total_mass_kg[0])
    ax = axes[0, 2]
    for k, stroke in enumerate(PAPER_STROKES_M):
        ax.plot(
            PAPER_SPEEDS_M_S,
            1e-3 * levels[k],
            "o",
            color=f"C{k}",
            label=f"elastic optimum mean, D = {int(stroke * 1e3)} mm",
        )
        ax.plot(speeds, 1e-3 * mass * speeds**2 / (2 * stroke), color=f"C{k}", label="M v0^2 / 2D")
    ax.set(title="(c) optimal constant force vs v0", xlabel="v0 [m/s]", ylabel="F [kN]")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    strokes = np.linspace(0.025, 0.06, 50)
    for j, speed in enumerate(PAPER_SPEEDS_M_S):
        ax.plot(
            1e3 * np.array(PAPER_STROKES_M),
            1e-3 * levels[:, j],
            "o",
            color=f"C{j}",
            label=f"elastic optimum, {speed} m/s",
        )
        ax.plot(1e3 * strokes, 1e-3 * mass * speed**2 / (2 * strokes), color=f"C{j}")
    ax.set(title="(d) optimal constant force vs D (lines: M v0^2/2D)", xlabel="D [mm]", ylabel="F [kN]")
    ax.legend(fontsize=7)
    i = PAPER_SPEEDS_M_S.index(SWEEP_CASE[0])
    head = _take(cases, i).head
    for solution, style, name in (
        (elastic, "-", "elastic opt."),
        (delta, "--", "delta opt."),
        (constant, ":", "constant F"),
    ):
        s = _take(solution, i)
        t = 1e3 * np.concatenate([s.time_s, s.free_time_s])
        states = jnp.concatenate([s.states, s.free_states])
        axes[1, 1].plot(t, _along(states, head.skull_velocity_m_s), style, color="C0", label=f"skull, {name}")
        axes[1, 1].plot(t, _along(states, head.bulk_velocity_m_s), style, color="C1", label=f"brain, {name}")
        relative_mm = 1e3 * _along(states, head.relative_displacement_m)
        deflection_mm = 1e3 * _along(states, head.spring_deflection_m)
        axes[1, 2].plot(t, relative_mm, style, color="C2", label=f"x_b - x_s, {name}")
        axes[1, 2].plot(t, deflection_mm, style, color="C3", label=f"x_1 - x_s, {name}")
    axes[1, 2].axhline(1e3 * float(elastic.creep_bound_m[i]), color="k", lw=0.8, label="creep bound M_b v0/(c1+c2)")
    axes[1, 1].set(title=f"(e) velocities, A-P {SWEEP_CASE[0]} m/s, 50 mm", xlabel="t [ms]", ylabel="v [m/s]")
    axes[1, 2].set(title="(f) relative displacement", xlabel="t [ms]", ylabel="[mm]")
    axes[1, 1].legend(fontsize=7)
    axes[1, 2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "ocp_fig6.png", dpi=110)


def constant_solution(problem, cases):
    """Constant force held until the head stops, reported like an optimum."""
    force = jax.vmap(lambda c: jnp.full(problem.num_intervals, c.constant_force_N))(cases)
    return jax.jit(jax.vmap(problem.summarise))(cases, force, cases.stopping_time_s)


def sweep():
    heads = [
        THIM.anterior_posterior(k1_N_m=kf * CALIBRATED_K1_N_M, c1_N_s_m=cf * CALIBRATED_C1_N_S_M)
        for kf in SWEEP_FACTORS
        for cf in SWEEP_FACTORS
    ]
    batch = jax.tree.map(lambda *leaves: jnp.stack(leaves), *[ImpactCase(h, *SWEEP_CASE) for h in heads])
    return {objective.name: ForceOCP(objective=objective).solve_batch(batch) for objective in (Elastic(), Delta())}


def summary(cases, elastic, delta, constant, swept) -> str:
    ap = paper_cases(("ap",))
    parts = jax.vmap(lambda c: constant_force_partition(c.head, c.speed_m_s, c.stroke_m))(ap)
    lines = [
        "# Optimal control of the impact force: results next to the paper's",
        "",
        "Generated by `python experiments/ocp_fig6.py` (figure: `ocp_fig6.png`). THIM k1, c1, c2 are calibrated, "
        "not published (`helmetopt/data/thim_calibration.json`). Formulation `wellposed`, N = 40 intervals, "
        "20 ms free window, force cap 3 M v0^2/(2D).",
        "",
        "## Energy partition, constant force M v0^2/(2D) until the head stops (A-P, 6 cases)",
        "",
        "| share | paper mean +- sd [%] | helmetopt mean +- sd [%] |",
        "|---|---|---|",
    ]
    for name, (mean, sd) in PAPER_PARTITION.items():
        values = 100 * np.asarray(getattr(parts, name))
        lines.append(f"| {name} | {mean:.2f} +- {sd:.2f} | {values.mean():.2f} +- {values.std(ddof=1):.2f} |")
    lines += [
        "",
        "Same partition at the `elastic` optimum (A-P, 6 cases): "
        + ", ".join(
            f"{name} {100 * np.mean(np.asarray(getattr(elastic.energy, name))[:6]):.2f} %" for name in PAPER_PARTITION
        ),
        "",
        "## Claim 1: optimum vs constant force (gap = constant / optimum - 1)",
        "",
        "The paper: optimal force ~constant, F_opt = M v0^2/(2D), t_f = 2D/v0. `delta` also lists the creep bound "
        "M_b v0/(c1+c2), which no force profile can beat.",
        "",
        "| case | F_c [N] | 2D/v0 [ms] | elastic opt [mm] | elastic const [mm] | gap [%] | elastic t_f [ms] | "
        "delta opt [mm] | delta const [mm] | gap [%] | creep bound [mm] | delta t_f [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, label in enumerate(LABELS):
        lines.append(
            f"| {label} | {float(cases.constant_force_N[i]):.0f} | {1e3 * float(cases.stopping_time_s[i]):.2f} | "
            f"{1e3 * float(elastic.objective_m[i]):.4f} | {1e3 * float(elastic.constant_force_objective_m[i]):.4f} | "
            f"{_gap_pct(elastic, i):.1f} | {1e3 * float(elastic.final_time_s[i]):.2f} | "
            f"{1e3 * float(delta.objective_m[i]):.4f} | {1e3 * float(delta.constant_force_objective_m[i]):.4f} | "
            f"{_gap_pct(delta, i):.1f} | {1e3 * float(delta.creep_bound_m[i]):.4f} "
            f"| {1e3 * float(delta.final_time_s[i]):.2f} |"
        )
    shape = [float(jnp.std(elastic.force_N[i]) / jnp.mean(elastic.force_N[i])) for i in range(12)]
    late = 100 * (np.asarray(elastic.final_time_s / cases.stopping_time_s) - 1)
    flat = float(elastic.force_N[2, -1] / cases.constant_force_N[2])  # A-P 9.3 m/s, 50 mm

    def gaps(solution):
        values = [_gap_pct(solution, i) for i in range(12)]
        return f"{min(values):.0f}-{max(values):.0f} %"

    lines += [
        "",
        "Elastic optimum force: coefficient of variation over [0, "
        f"t_f] {100 * min(shape):.1f}-{100 * max(shape):.1f} % "
        "(IPOPT finds the same profile): over the first ~3 ms the held force alternates (down to zero in the shortest "
        "stops), cancelling at the nodes the skull-brain ringing that a force step excites, then it is flat near "
        f"M v0^2/(2D) ({flat:.2f} of it for A-P 9.3 m/s, 50 mm) with t_f {late.min():.0f}-{late.max():.0f} % above "
        f"2D/v0. So the optimum is about constant as the paper says, but the constant force itself is {gaps(elastic)} "
        f"worse in `elastic` and {gaps(delta)} worse in `delta` (whose optimum sits on the creep bound with a decaying "
        "force and a long t_f). The alternation is a feature of the node-sampled ZOH problem; a force-rate limit would "
        "smooth it (not added).",
        "",
        f"## Sweep of c1 and k1 (A-P, {SWEEP_CASE[0]} m/s, "
        f"{int(SWEEP_CASE[1] * 1e3)} mm; factors on the calibrated values)",
        "",
        "| k1 factor | c1 factor | elastic gap [%] | delta gap [%] | delta opt / creep bound |",
        "|---|---|---|---|---|",
    ]
    for n, (kf, cf) in enumerate((kf, cf) for kf in SWEEP_FACTORS for cf in SWEEP_FACTORS):
        e, d = swept["elastic"], swept["delta"]
        lines.append(
            f"| {kf} | {cf} | {_gap_pct(e, n):.1f} | {_gap_pct(d, n):.1f} | "
            f"{float(d.objective_m[n] / d.creep_bound_m[n]):.3f} |"
        )
    return "\n".join(lines) + "\n"


def bench_section() -> str:
    """JAX-vs-CasADi agreement and the ``paper`` collapse, from the benchmark's JSON."""
    bench = json.loads(BENCH.read_text())
    lines = ["", "## JAX vs CasADi and the `paper` formulation (from `benchmarks/out/bench_ocp.json`)", ""]
    for run in bench["runs"]:
        lines.append(
            f"- {run['formulation']} / {run['objective']}: max |objective difference| "
            f"{100 * run['max_abs_objective_rel_diff']:.3f} %, max force L2 difference "
            f"{100 * run['max_force_rel_l2_diff']:.2f} %, degenerate (JAX, CasADi): "
            f"{sum(r['jax_degenerate'] for r in run['cases'])}/12, "
            f"{sum(r['casadi_degenerate'] for r in run['cases'])}/12"
        )
    paper = next(run for run in bench["runs"] if run["formulation"] == "paper")
    lines.append(
        f"- `paper` t_f range (CasADi): {1e3 * min(r['casadi_t_f_s'] for r in paper['cases']):.3f}-"
        f"{1e3 * max(r['casadi_t_f_s'] for r in paper['cases']):.3f} ms vs the paper's 2D/v0 = 6.5-18.2 ms: "
        "the literal formulation collapses and is reported as degenerate."
    )
    return "\n".join(lines) + "\n"


def main() -> None:
    if sys.argv[1:] == ["--bench-only"]:  # the benchmark finished after the solves below
        with open(OUT / "ocp_summary.md", "a") as summary_file:
            summary_file.write(bench_section() + "\n")
        return
    OUT.mkdir(exist_ok=True)
    cases = paper_cases()
    elastic = ForceOCP(objective=Elastic()).solve_batch(cases)
    delta = ForceOCP(objective=Delta()).solve_batch(cases)
    constant = constant_solution(ForceOCP(objective=Delta()), cases)
    plot(cases, elastic, delta, constant)
    text = summary(cases, elastic, delta, constant, sweep())
    (OUT / "ocp_summary.md").write_text(text + (bench_section() + "\n" if BENCH.exists() else ""))
    print((OUT / "ocp_summary.md").read_text())


if __name__ == "__main__":
    main()
