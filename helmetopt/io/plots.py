"""PNG figures of an optimisation: schedule, force vs stroke, history, per-test metrics.

Figures are built with matplotlib's object API (:class:`matplotlib.figure.Figure`), which
renders files without pyplot: importing this module leaves matplotlib's backend, and
any figure a caller's pyplot holds, as they were.
"""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .._atomic import atomic_path

DPI = 120


def save_figure(figure: Figure, path: Path, dpi: int = DPI) -> None:
    """Write ``figure`` to ``path`` (format from its suffix) atomically."""
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=dpi)


def plot_schedule(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """Orifice area [mm^2] vs stroke [mm] for each labelled (stroke m, area m^2) curve."""
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for label, (stroke, area) in curves.items():
        ax.plot(1e3 * np.asarray(stroke), 1e6 * np.asarray(area), label=label)
    ax.set(xlabel="stroke s [mm]", ylabel="orifice area A_o [mm^2]", title="Orifice schedule")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def plot_force_stroke(
    path: Path, traces: dict[str, tuple[np.ndarray, np.ndarray]], levels: dict[str, float] = {}
) -> None:
    """Pad force [kN] vs stroke [mm] per labelled trace; dashed lines at ``levels`` [N]."""
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for label, (stroke, force) in traces.items():
        ax.plot(1e3 * np.asarray(stroke), 1e-3 * np.asarray(force), label=label)
    for label, level in levels.items():
        ax.axhline(1e-3 * level, linestyle="--", linewidth=0.8, color="grey")
    ax.set(xlabel="stroke s [mm]", ylabel="force [kN]", title="Force vs stroke")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_location_schedules(
    path: Path, optimised: dict[str, tuple[np.ndarray, np.ndarray]], start: dict[str, tuple[np.ndarray, np.ndarray]]
) -> None:
    """Orifice area [mm^2] vs stroke [mm] of every location (one colour each) for the
    optimised design (solid) and the starting design (dashed; one grey curve if the
    start is the same at every location), from (stroke m, area m^2) curves."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    colours = [f"C{i % 10}" for i in range(len(optimised))]
    for colour, (name, (stroke, area)) in zip(colours, optimised.items()):
        ax.plot(1e3 * np.asarray(stroke), 1e6 * np.asarray(area), color=colour, label=name)
    curves = list(start.values())
    shared = all(np.array_equal(c[0], curves[0][0]) and np.array_equal(c[1], curves[0][1]) for c in curves)
    for colour, (name, (stroke, area)) in zip(colours, start.items()):
        ax.plot(
            1e3 * np.asarray(stroke),
            1e6 * np.asarray(area),
            linestyle="--",
            linewidth=1.0,
            color="grey" if shared else colour,
            label="start" if shared else f"{name} start",
        )
        if shared:
            break
    ax.set(
        xlabel="stroke s [mm]",
        ylabel="orifice area A_o [mm^2]",
        title="Orifice schedule per location (solid: optimised, dashed: start)",
    )
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def plot_force_stroke_designs(
    path: Path,
    optimised: dict[str, tuple[np.ndarray, np.ndarray]],
    start: dict[str, tuple[np.ndarray, np.ndarray]],
    title: str,
) -> None:
    """Pad force [kN] vs stroke [mm] per labelled trace (e.g. one per speed; stroke m,
    force N) of the optimised design (solid) and the starting design (dashed, same
    colour)."""
    fig = Figure(figsize=(7, 4.5))
    ax = fig.subplots()
    for i, label in enumerate(optimised):
        for traces, style, suffix in ((optimised, "-", ""), (start, "--", " start")):
            stroke, force = traces[label]
            ax.plot(
                1e3 * np.asarray(stroke),
                1e-3 * np.asarray(force),
                linestyle=style,
                color=f"C{i % 10}",
                linewidth=1.5 if style == "-" else 1.0,
                label=label + suffix,
            )
    ax.set(xlabel="stroke s [mm]", ylabel="force [kN]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def plot_history(path: Path, history: list[dict]) -> None:
    """Objective (log scale) vs iteration."""
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    ax.semilogy([row["iteration"] for row in history], [row["objective"] for row in history])
    ax.set(xlabel="iteration", ylabel="objective J", title="Objective history")
    fig.tight_layout()
    save_figure(fig, path)


def plot_metrics(path: Path, labels: list[str], before: dict, after: dict) -> None:
    """One panel per metric: per-test bars before and after optimisation."""
    names = list(before)
    fig = Figure(figsize=(max(6, 0.4 * len(labels)), 2.2 * len(names)))
    axes = fig.subplots(len(names), 1, squeeze=False)
    x = np.arange(len(labels))
    for ax, name in zip(axes[:, 0], names):
        ax.bar(x - 0.2, before[name], width=0.4, label="initial")
        ax.bar(x + 0.2, after[name], width=0.4, label="optimised")
        ax.set_ylabel(name, fontsize=8)
        ax.set_xticks(x, labels, fontsize=7)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_neck_certification(path: Path, reports: list[dict]) -> None:
    """Head rotation [deg] and OC moment [N m] against time [ms] for each mode's
    pendulum test, with the 49 CFR 572.33 peak corridors drawn as boxes (value range
    over time window) and the return-through-zero windows as bars on the axis."""
    fig = Figure(figsize=(5.5 * len(reports), 6.5))
    axes = fig.subplots(2, len(reports), squeeze=False)
    for column, report in enumerate(reports):
        response, corridor = report["response"], report["corridor"]
        time_ms = 1e3 * np.asarray(response.time_s)
        panels = (
            (
                np.degrees(np.asarray(response.rotation_rad)),
                "head rotation [deg]",
                "peak_rotation_deg",
                "peak_rotation_time_ms",
                "rotation_zero_time_ms",
            ),
            (
                np.asarray(response.oc_moment_N_m),
                "moment about the OC [N m]",
                "peak_moment_N_m",
                "peak_moment_time_ms",
                "moment_zero_time_ms",
            ),
        )
        for row, (signal, label, value_key, time_key, zero_key) in enumerate(panels):
            ax = axes[row][column]
            ax.plot(time_ms, signal, color="C0", label="helmetopt")
            (low, high), (t0, t1) = corridor[value_key], corridor[time_key]
            ax.add_patch(Rectangle((t0, low), t1 - t0, high - low, color="C1", alpha=0.35, label="peak corridor"))
            z0, z1 = corridor[zero_key]
            ax.plot([z0, z1], [0, 0], color="C3", linewidth=5, alpha=0.6, label="return through zero")
            ax.axhline(0.0, color="grey", linewidth=0.5)
            ax.set(xlabel="time [ms]", ylabel=label, xlim=(0, 200))
            ax.set_title(
                f"{report['mode']} at {report['pendulum_speed_m_s']} m/s "
                f"({'inside' if report['inside_corridor'] else 'OUTSIDE'} corridors)",
                fontsize=10,
            )
            ax.legend(fontsize=8, loc="upper right")
    fig.suptitle("Hybrid III neck pendulum test (49 CFR 572.33)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, path)


def plot_pareto(path: Path, points: list[dict], x_label: str, y_label: str, x_scale: float = 1.0) -> None:
    """A Pareto front: ``y_mean`` against ``x`` (times ``x_scale``) per point; the
    non-dominated feasible points joined, dominated ones hollow, infeasible ones crossed."""
    fig = Figure(figsize=(6, 4.2))
    ax = fig.subplots()
    front = sorted((p for p in points if p["non_dominated"]), key=lambda p: p["x"])
    ax.plot([x_scale * p["x"] for p in front], [p["y_mean"] for p in front], "o-", label="front")
    others = [p for p in points if p["feasible"] and not p["non_dominated"]]
    if others:
        ax.plot([x_scale * p["x"] for p in others], [p["y_mean"] for p in others], "o", mfc="none", label="dominated")
    infeasible = [p for p in points if not p["feasible"]]
    if infeasible:
        ax.plot([x_scale * p["x"] for p in infeasible], [p["y_mean"] for p in infeasible], "x", label="infeasible")
    ax.set(xlabel=x_label, ylabel=y_label, title="Pareto front (epsilon-constraint)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_pad_fit(path: Path, traces: list[tuple], pad: str) -> None:
    """Measured (solid) against fitted (dashed) force, against stroke and against time:
    ``traces`` holds ``(time_s, stroke_m, measured_force_N, fitted_force_N)`` per drop."""
    fig = Figure(figsize=(10, 4))
    by_stroke, by_time = fig.subplots(1, 2)
    for i, (time_s, stroke_m, measured, fitted) in enumerate(traces):
        colour = f"C{i % 10}"
        by_stroke.plot(1e3 * stroke_m, measured, color=colour, label=f"drop {i + 1} measured")
        by_stroke.plot(1e3 * stroke_m, fitted, "--", color=colour, label=f"drop {i + 1} fitted")
        by_time.plot(1e3 * time_s, measured, color=colour)
        by_time.plot(1e3 * time_s, fitted, "--", color=colour)
    by_stroke.set(xlabel="stroke [mm]", ylabel="force [N]", title=f"{pad} pad: force vs stroke")
    by_time.set(xlabel="time from contact [ms]", ylabel="force [N]", title="force vs time")
    by_stroke.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
