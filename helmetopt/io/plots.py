"""PNG figures: an optimisation's schedule, force vs stroke, history and per-test metrics;
a drop's time histories; per-location bars of helmets; an optimal force profile.

Figures are built with matplotlib's object API (:class:`matplotlib.figure.Figure`), which
renders files without pyplot: importing this module leaves matplotlib's backend, and
any figure a caller's pyplot holds, as they were.
"""

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .._atomic import atomic_path
from .._validate import Numbers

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
    path: Path,
    optimised: dict[str, tuple[np.ndarray, np.ndarray]],
    start: dict[str, tuple[np.ndarray, np.ndarray]],
    title: str = "Orifice schedule per location (solid: optimised, dashed: start)",
    start_label: str = "start",
) -> None:
    """Orifice area [mm^2] vs stroke [mm] of every location (one colour each) for the
    optimised design (solid) and the starting design (dashed; one grey curve if the
    start is the same at every location), from (stroke m, area m^2) curves; a liner
    design's regions take the locations' place (``evaluate --design LINER.json --plot``)."""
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
            label=start_label if shared else f"{name} {start_label}",
        )
        if shared:
            break
    ax.set(
        xlabel="stroke s [mm]",
        ylabel="orifice area A_o [mm^2]",
        title=title,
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
    ax.set(xlabel="iteration", ylabel="objective (terms over their start values)", title="Objective history")
    fig.tight_layout()
    save_figure(fig, path)


METRIC_LABELS = {
    "peak_force_N": "peak force [N]",
    "hic15": "HIC15 [-]",
    "max_relative_displacement_m": "max brain-skull disp. [m]",
    "damage": "DAMAGE [-]",
    "peak_angular_accel_rad_s2": "peak alpha [rad/s$^2$]",
    "peak_angular_velocity_rad_s": "peak omega [rad/s]",
    "peak_linear_accel_g": "peak accel [g]",
    "bric": "BrIC [-]",
    "mps95": "MPS95 (KTH network) [-]",
    "csdm15": "CSDM15 (KTH network) [-]",
    "combined_metric": "combined metric [-]",
    "concussion_risk": "concussion risk per test [-]",
    "stroke_used_m": "stroke used [m]",
}
"""Axis labels, with units, of the per-test metrics by key: the names the text reports
give the same quantities (``helmetopt.cli.optimize.TERM_LABELS``, compare's rows)."""


def metric_label(key: str) -> str:
    """The axis label of metric ``key`` (the key itself, underscores as spaces, if unknown)."""
    return METRIC_LABELS.get(key, key.replace("_", " "))


def _bar_panels(
    path: Path, labels: list[str], series: dict[str, dict[str, Numbers]], metrics: list[str], title: str
) -> None:
    """One panel per metric key, a group of bars per label, one bar per series (in a
    colour each); ticks turned so that long labels do not overlap."""
    names = list(series)
    width = 0.8 / len(names)
    fig = Figure(figsize=(max(6.0, 0.25 * len(labels) * len(names) + 2.0), 2.3 * len(metrics) + 0.8))
    axes = fig.subplots(len(metrics), 1, squeeze=False, sharex=True)
    x = np.arange(len(labels))
    for ax, metric in zip(axes[:, 0], metrics):
        for i, name in enumerate(names):
            offset = (i - (len(names) - 1) / 2) * width
            ax.bar(x + offset, np.asarray(series[name][metric]), width=width, color=f"C{i % 10}", label=name)
        ax.set_ylabel(metric_label(metric), fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="y", alpha=0.3)
    bottom = axes[-1, 0]
    bottom.set_xticks(x, labels, fontsize=7, rotation=45 if max(map(len, labels)) > 3 else 0, ha="right")
    # Above the top panel, where no bar can hide under it.
    axes[0, 0].legend(fontsize=7, ncol=min(len(names), 6), loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def plot_metrics(path: Path, labels: list[str], before: dict, after: dict) -> None:
    """One panel per metric: per-test bars before and after optimisation."""
    _bar_panels(path, labels, {"initial": before, "optimised": after}, list(before), "Per-test metrics")


def plot_location_bars(
    path: Path, location_labels: list[str], series: dict[str, dict[str, Numbers]], metrics: list[str], title: str
) -> None:
    """Per-location bars of each labelled helmet or design: ``series[name][metric]``
    holds one value per location (``location_labels``), one panel per metric key."""
    _bar_panels(path, location_labels, series, metrics, title)


def plot_drop(
    path: Path,
    time_s: np.ndarray,
    force_N: np.ndarray,
    head_accel_g: np.ndarray,
    stroke_m: np.ndarray,
    relative_displacement_m: np.ndarray | None,
    constant_force_N: float,
    title: str,
) -> None:
    """A drop's force [kN], head-CG deceleration [g] and (THIM only: ``None`` for a rigid
    head) brain-skull displacement x_b - x_s [mm] against time [ms], and force against
    stroke [mm], with the constant-force level M v0^2 / (2D) dashed."""
    panels = 4 if relative_displacement_m is not None else 3
    fig = Figure(figsize=(10, 7) if panels == 4 else (13, 3.8))
    axes = fig.subplots(2, 2).ravel() if panels == 4 else fig.subplots(1, 3)
    time_ms, force_kN = 1e3 * np.asarray(time_s), 1e-3 * np.asarray(force_N)
    level_kN = 1e-3 * constant_force_N
    by_time = [
        (force_kN, "pad force [kN]"),
        (np.asarray(head_accel_g), "head-CG deceleration [g]"),
    ]
    if relative_displacement_m is not None:
        by_time.append((1e3 * np.asarray(relative_displacement_m), "brain-skull disp. $x_b - x_s$ [mm]"))
    for ax, (signal, label) in zip(axes, by_time):
        ax.plot(time_ms, signal, color="C0")
        ax.set(xlabel="time [ms]", ylabel=label)
        ax.grid(alpha=0.3)
    axes[0].axhline(level_kN, linestyle="--", color="grey", linewidth=0.8, label="constant-force level")
    axes[0].legend(fontsize=7)
    stroke_ax = axes[len(by_time)]
    stroke_ax.plot(1e3 * np.asarray(stroke_m), force_kN, color="C1")
    stroke_ax.axhline(level_kN, linestyle="--", color="grey", linewidth=0.8)
    stroke_ax.set(xlabel="stroke [mm]", ylabel="pad force [kN]", title="force vs stroke")
    stroke_ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)


def plot_ocp_force(
    path: Path, time_s: Numbers, force_N: Numbers, constant_force_N: float, stopping_time_s: float, title: str
) -> None:
    """The optimal force [kN], held constant over each interval between ``time_s``
    [s] (one edge more than forces), against time [ms], next to the constant force
    M v0^2 / (2D) held for the rigid stop 2D / v0 (dashed)."""
    fig = Figure(figsize=(6.5, 4))
    ax = fig.subplots()
    ax.stairs(1e-3 * np.asarray(force_N), 1e3 * np.asarray(time_s), color="C0", linewidth=1.5, label="optimal force")
    ax.stairs(
        [1e-3 * constant_force_N],
        [0.0, 1e3 * stopping_time_s],
        color="grey",
        linestyle="--",
        linewidth=1.0,
        label="constant force $M v_0^2 / 2D$",
    )
    ax.set(xlabel="time [ms]", ylabel="force on the skull [kN]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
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


def plot_liner(
    path: Path,
    positions_m: Numbers,
    region_of_damper: Numbers,
    region_names: list[str],
    stroke_fraction: Numbers,
    title: str,
) -> None:
    """A liner's dampers on the head, twice: coloured by region (top row) and by the
    largest fraction of its stroke a damper used over the tests (bottom row; above 1 it
    bottomed out). Each row has a top view (x forward, y left, head axes [mm]) and a map
    of every damper's azimuth (from forward, positive to the left) and elevation [deg]
    from the head CG, on which no damper hides another."""
    points = np.asarray(positions_m, dtype=float)
    regions = np.asarray(region_of_damper, dtype=int)
    fraction = np.asarray(stroke_fraction, dtype=float)
    azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    elevation = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    fig = Figure(figsize=(11, 8))
    axes = fig.subplots(2, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    views = (
        (1e3 * points[:, 1], 1e3 * points[:, 0], "y (left) [mm]", "x (forward) [mm]", "top view"),
        (azimuth, elevation, "azimuth, + to the left [deg]", "elevation [deg]", "azimuth-elevation map"),
    )
    colours = np.asarray([f"C{r % 10}" for r in regions])
    scale = max(1.0, float(np.max(fraction))) if fraction.size else 1.0
    for column, (u, v, u_label, v_label, name) in enumerate(views):
        top, bottom = axes[0, column], axes[1, column]
        for r, region in enumerate(region_names):
            mine = regions == r
            top.scatter(u[mine], v[mine], c=colours[mine], s=60, label=region, edgecolors="k", linewidths=0.5)
        shown = bottom.scatter(
            u, v, c=fraction, cmap="viridis", vmin=0.0, vmax=scale, s=60, edgecolors="k", linewidths=0.5
        )
        for ax, what in ((top, "by region"), (bottom, "by the largest fraction of its stroke used")):
            ax.set(xlabel=u_label, ylabel=v_label)
            ax.set_title(f"{name}, {what}", fontsize=9)
            ax.grid(alpha=0.3)
        if column == 0:
            for ax in (top, bottom):
                ax.set_aspect("equal")
                ax.invert_xaxis()  # looking down on the head: its left on the plot's left
        else:
            top.legend(fontsize=7, title="region", title_fontsize=7, loc="best")
            fig.colorbar(shown, ax=bottom, label="stroke used / stroke [-]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
