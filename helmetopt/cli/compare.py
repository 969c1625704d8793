"""``helmetopt compare``: designs (or built-in helmets) side by side on the 24-test
matrix (or a user's ``--matrix``), simulated as ``helmetopt evaluate`` simulates them."""

from . import _progress
from ._common import emit, fail, plot_folder
from ._matrix import (
    LOCATION_METRICS,
    add_matrix_argument,
    add_model_argument,
    evaluate_helmet,
    expected_concussions,
    labels,
    plot_locations,
    strain_summary,
    warn_strain_extrapolation,
)

MEAN_METRICS = {
    "mean_damage": ("damage", "mean DAMAGE"),
    "mean_mps95": ("mps95", "mean MPS95"),
    "mean_csdm15": ("csdm15", "mean CSDM15"),
    "mean_peak_angular_accel_rad_s2": ("peak_angular_accel_rad_s2", "mean peak alpha [rad/s^2]"),
    "mean_peak_angular_velocity_rad_s": ("peak_angular_velocity_rad_s", "mean peak omega [rad/s]"),
    "mean_hic15": ("hic15", "mean HIC15"),
    "mean_peak_linear_accel_g": ("peak_linear_accel_g", "mean peak accel [g]"),
}
"""Summary key -> (per-test metric it averages, label in the table)."""
PER_TEST = LOCATION_METRICS
STRAIN_VALIDITY_KEYS = ("strain_out_of_distribution_tests", "strain_max_abs_feature_z")
"""Per entry: how many tests' strains extrapolate the network, and the largest |z|."""
"""Per-test metrics in the table (and, averaged per location, in the bar plot)."""
PLOT_FILE = "compare.png"


def register(commands) -> None:
    parser = commands.add_parser(
        "compare",
        help="compare designs or helmets on the 24-test matrix or a --matrix file (CM, DAMAGE, HIC15, concussions)",
        description="Score each entry on the matrix and compare it with the first entry (the reference). A "
        "difference is 100 (entry - reference) / |reference| in percent of the reference: positive where the "
        "entry is higher, negative where it is lower (lower is better for every measure shown). The table says "
        "'higher' or 'lower' in words; --json keeps the signed difference_percent and adds direction "
        "('higher', 'lower', 'equal', or null where the reference is 0).",
    )
    parser.add_argument(
        "designs",
        nargs="+",
        metavar="DESIGN",
        help="a design.json, a liner design (helmetopt liner-design; the 3-D model), a fit.json of fit-pad (its "
        "fitted pad law over the matrix), or a built-in helmet (foam, cone, air, beam, liquid); differences are "
        "against the first, 100 (entry - first) / |first| %%: positive (shown as 'higher') where the entry is higher",
    )
    add_matrix_argument(parser)
    add_model_argument(
        parser,
        "the model the design files were optimised on (a liner design: 3d; a per-location design among liner "
        "designs is mapped onto the liner), else planar",
    )
    parser.add_argument(
        "--helmets",
        action="store_true",
        help="also compare with each conventional helmet (foam, cone, air, beam) not listed",
    )
    parser.add_argument("--plot", metavar="DIR", help=f"write {PLOT_FILE} (per-location bars of each entry) here")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def difference_percent(value: float, reference: float) -> float | None:
    """``100 (value - reference) / |reference|``; None where the reference is 0."""
    return None if reference == 0 else 100.0 * (value - reference) / abs(reference)


def direction(percent: float | None) -> str | None:
    """A difference in words: ``higher``, ``lower``, ``equal`` (None where the reference is 0)."""
    if percent is None:
        return None
    return "higher" if percent > 0 else "lower" if percent < 0 else "equal"


def _entry(name: str) -> tuple[str, str | None]:
    """``(helmet, design file)`` of a command-line entry (a fit.json is a helmet)."""
    from pathlib import Path

    from ..io.pad_fit_file import is_pad_fit_file
    from ..scenarios.helmets import HELMETS

    if name in HELMETS:
        return name, None
    if not Path(name).is_file():
        fail(f"{name!r} is neither a design file, a fit.json nor a built-in helmet ({', '.join(HELMETS)})")
    return (name, None) if is_pad_fit_file(name) else ("liquid", name)


def compare_model(given: str | None, designs: list[str]) -> tuple[str, str]:
    """``(model, source)`` of a comparison of these design files: ``--model`` if given
    (a liner design refuses the planar model), else the one model their records name
    (:func:`~._matrix.design_model`; a liner design: 3d), else planar. A liner design
    puts every entry on the 3-D model: a per-location design optimised on the planar
    model is then scored on the liner as ``evaluate --model 3d`` scores it (its damper on
    the elements of its regions, docs/liner.md), with a line on stderr. Design files
    recorded on different models without a liner design exit 2 naming two of them."""
    from ._matrix import design_model, is_liner, read_any_design, resolved_model

    liners = [name for name in designs if is_liner(read_any_design(name))]
    if given is not None or not designs:
        for name in designs:  # the liner's refusal of the planar model, the records' notes
            resolved_model(given, name, "compare")
        return (given or "planar"), ("--model" if given else "default")
    recorded = {name: design_model(name) for name in designs}
    if liners:
        for name, model in recorded.items():
            if model == "planar":
                _progress.say(
                    f"compare: {name} was optimised on the planar model: scoring it on the 3-D model with "
                    f"the liner designs ({liners[0]}), its damper on the liner elements of its regions"
                )
        return "3d", "liner design"
    models = {model for model in recorded.values() if model is not None}
    if len(models) > 1:
        first = next(name for name, model in recorded.items() if model == "planar")
        other = next(name for name, model in recorded.items() if model not in (None, "planar"))
        fail(
            f"{first} was optimised on the planar model and {other} on the {recorded[other]} model: give --model "
            "planar or --model 3d to score every entry on one"
        )
    if models:
        (model,) = models
        _progress.say(f"compare: the design files were optimised on the {model} model: scoring every entry on it")
        return model, "design files"
    return "planar", "default"


def summarise(metrics, score) -> dict:
    """The headline numbers of one helmet over the matrix."""
    import numpy as np

    return {
        "combined_metric": float(score.combined_metric),
        **{key: float(np.mean(getattr(metrics, metric))) for key, (metric, _) in MEAN_METRICS.items()},
        "expected_concussions": {name: float(e["expected"]) for name, e in expected_concussions(score).items()},
    }


def run(args) -> int:
    import numpy as np

    from ..scenarios.helmets import CONVENTIONAL_HELMETS
    from ..scenarios.matrix import load_test_matrix
    from ._report import design_certification

    given = list(args.designs)
    if args.helmets:
        given += [helmet for helmet in CONVENTIONAL_HELMETS if helmet not in given]
    if len(given) < 2:
        fail("give at least two designs or helmets to compare")
    entries = [_entry(name) for name in given]
    args.model, model_source = compare_model(args.model, [design for _, design in entries if design is not None])
    matrix = load_test_matrix(args.matrix)
    folder = plot_folder(args.plot, (PLOT_FILE,))
    names = labels(given)
    results = []
    for i, ((helmet, design), name) in enumerate(zip(entries, names), start=1):
        _progress.say(f"compare: {i}/{len(entries)} {name}")
        results.append(evaluate_helmet(helmet, design, matrix, args.model))
    summaries = {name: summarise(metrics, score) for name, (_, metrics, score) in zip(names, results)}
    reference = summaries[names[0]]
    differences = {}
    for name, summary in list(summaries.items())[1:]:
        scalars = {key: value for key, value in summary.items() if key != "expected_concussions"}
        differences[name] = {key: difference_percent(value, reference[key]) for key, value in scalars.items()}
        differences[name]["expected_concussions"] = {
            risk: difference_percent(value, reference["expected_concussions"][risk])
            for risk, value in summary["expected_concussions"].items()
        }
    directions = {
        name: {
            **{key: direction(value) for key, value in diffs.items() if key != "expected_concussions"},
            "expected_concussions": {risk: direction(v) for risk, v in diffs["expected_concussions"].items()},
        }
        for name, diffs in differences.items()
    }
    tests = [
        {
            "test": label,
            **{
                name: {metric: float(np.asarray(getattr(metrics, metric))[t]) for metric in PER_TEST}
                for name, (_, metrics, _) in zip(names, results)
            },
        }
        for t, label in enumerate(matrix.test_labels())
    ]
    payload = {
        "designs": names,
        "reference": names[0],
        "matrix_file": args.matrix,
        "model": args.model,
        "model_source": model_source,
        "num_tests": matrix.num_tests,
        "summary": summaries,
        "difference_percent": differences,
        "difference_definition": "100 (entry - reference) / |reference|: positive where the entry is higher",
        "direction": directions,
        "tests": tests,
        "certification": {
            name: design_certification(design, "compare")
            for name, (_, design) in zip(names, entries)
            if design is not None
        },
        "strain_validity": {},
        "plot_file": None,
    }
    if folder is not None:
        by_name = {name: metrics for name, (_, metrics, _) in zip(names, results)}
        payload["plot_file"] = str(plot_locations(folder / PLOT_FILE, matrix, by_name))
    for name, (_, metrics, _) in zip(names, results):
        flags = strain_summary(metrics)
        payload["strain_validity"][name] = {key: flags[key] for key in STRAIN_VALIDITY_KEYS}
        warn_strain_extrapolation({**flags, "num_tests": matrix.num_tests}, name)
    emit(payload, args.json, _render)
    return 0


def _percent(value) -> str:
    """``3.80 % higher``, ``<0.01 % lower``, ``equal`` or ``n/a`` (reference 0)."""
    if value is None:
        return "n/a"
    if value == 0:
        return "equal"
    size = "<0.01" if abs(value) < 0.005 else f"{abs(value):.2f}"  # never "0.00 % lower"
    return f"{size} % {direction(value)}"


def _matrix_text(p: dict) -> str:
    """``24-test matrix`` or ``2-test matrix my.toml``."""
    return f"{p['num_tests']}-test matrix" + ("" if p["matrix_file"] is None else f" {p['matrix_file']}")


def _render(p: dict) -> str:
    names, reference = p["designs"], p["reference"]
    width = max(14, *(len(name) for name in names))
    headers = [f"{name} vs {reference}" for name in names[1:]]
    diff_width = max(16, *(len(header) for header in headers)) if headers else 16
    model = "" if p.get("model", "planar") == "planar" else f", {p['model']} model"
    lines = [
        f"compare: {', '.join(names)} on the {_matrix_text(p)}{model} (differences against {reference}, "
        f"in % of {reference}'s value)",
        f"  {'':30}"
        + "".join(f" {name:>{width}}" for name in names)
        + "".join(f" {header:>{diff_width}}" for header in headers),
    ]
    rows = [("combined_metric", "combined metric (eq. 8)")] + [(key, label) for key, (_, label) in MEAN_METRICS.items()]
    for key, label in rows:
        values = "".join(f" {p['summary'][name][key]:>{width}.4g}" for name in names)
        diffs = "".join(f" {_percent(p['difference_percent'][name][key]):>{diff_width}}" for name in names[1:])
        lines.append(f"  {label:30}{values}{diffs}")
    lines.append(f"  expected concussions over the {p['num_tests']} tests:")
    for risk in p["summary"][names[0]]["expected_concussions"]:
        values = "".join(f" {p['summary'][name]['expected_concussions'][risk]:>{width}.4g}" for name in names)
        diffs = "".join(
            f" {_percent(p['difference_percent'][name]['expected_concussions'][risk]):>{diff_width}}"
            for name in names[1:]
        )
        lines.append(f"    {risk:28}{values}{diffs}")
    return "\n".join(lines + _certification_lines(p.get("certification") or {}))


def _certification_lines(reports: dict[str, dict]) -> list[str]:
    """One certification table per protocol and location set, a column per design."""
    from ._report import certification_rows

    groups: dict[str, dict] = {}
    for name, report in reports.items():
        key = repr((report["protocol"], [row["location"] for row in report["locations"]]))
        groups.setdefault(key, {})[name] = report
    return [line for group in groups.values() for line in certification_rows(group)]
