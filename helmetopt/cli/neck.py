"""``helmetopt neck-certification``: the 49 CFR 572.33 pendulum test of the neck model."""

from pathlib import Path

from . import _progress
from ._common import EXIT_SOLVER_FAILURE, LazyChoices, emit, fail

MODES = LazyChoices("helmetopt.scenarios.neck_pendulum", "MODES", extra=("both",))

REPORTED = (
    "mode",
    "pendulum_speed_m_s",
    "peak_rotation_deg",
    "peak_rotation_time_s",
    "peak_moment_N_m",
    "peak_moment_time_s",
    "rotation_zero_time_s",
    "moment_zero_time_s",
    "corridor",
    "checks",
    "pulse_inside_corridor",
    "inside_corridor",
)


def register(commands) -> None:
    parser = commands.add_parser(
        "neck-certification", help="simulate the Hybrid III neck pendulum test (49 CFR 572.33)"
    )
    parser.add_argument("--mode", choices=MODES, default="both", metavar="MODE", help="test mode: %(choices)s [both]")
    parser.add_argument("--plot", metavar="FILE", help="write the rotation and moment histories to this PNG")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def run(args) -> int:
    from ..models.neck import HybridIIIHeadNeck
    from ..scenarios.neck_pendulum import MODES, certification_report, load_pendulum_test

    plot = Path(args.plot) if args.plot else None
    if plot is not None and (plot.is_dir() or not plot.parent.is_dir()):
        fail(f"--plot {args.plot}: give a PNG file path in an existing folder")
    head_neck = HybridIIIHeadNeck.from_toml()
    modes = MODES if args.mode == "both" else (args.mode,)
    with _progress.phase(f"neck-certification: simulating {', '.join(modes)}", compiles="neck-certification"):
        reports = [certification_report(head_neck, load_pendulum_test(mode)) for mode in modes]
    if any(not report["solver_succeeded"] for report in reports):
        fail("the pendulum simulation did not converge", EXIT_SOLVER_FAILURE)
    if plot is not None:
        from ..io.plots import plot_neck_certification

        plot_neck_certification(plot, reports)
    results = [{key: report[key] for key in REPORTED} for report in reports]
    payload = (
        results[0]
        if len(results) == 1
        else {"modes": results, "inside_corridor": all(r["inside_corridor"] for r in results)}
    )
    emit(payload, args.json, _render)
    return 0


def _render(payload: dict) -> str:
    results = payload.get("modes", [payload])
    lines = []
    for r in results:
        c = r["corridor"]
        lines += [
            f"{r['mode']} at {r['pendulum_speed_m_s']} m/s: {'inside' if r['inside_corridor'] else 'OUTSIDE'} "
            "the 49 CFR 572.33 corridors",
            f"  peak rotation {r['peak_rotation_deg']:.1f} deg at {1e3 * r['peak_rotation_time_s']:.1f} ms "
            f"(corridor {c['peak_rotation_deg'][0]:g}-{c['peak_rotation_deg'][1]:g} deg at "
            f"{c['peak_rotation_time_ms'][0]:g}-{c['peak_rotation_time_ms'][1]:g} ms)",
            f"  peak OC moment {r['peak_moment_N_m']:.1f} N m at {1e3 * r['peak_moment_time_s']:.1f} ms "
            f"(corridor {c['peak_moment_N_m'][0]:g}-{c['peak_moment_N_m'][1]:g} N m at "
            f"{c['peak_moment_time_ms'][0]:g}-{c['peak_moment_time_ms'][1]:g} ms)",
            f"  back through zero: rotation {1e3 * r['rotation_zero_time_s']:.1f} ms "
            f"({c['rotation_zero_time_ms'][0]:g}-{c['rotation_zero_time_ms'][1]:g}), moment "
            f"{1e3 * r['moment_zero_time_s']:.1f} ms ({c['moment_zero_time_ms'][0]:g}-{c['moment_zero_time_ms'][1]:g})",
        ]
    return "\n".join(lines)
