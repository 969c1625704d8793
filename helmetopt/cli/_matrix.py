"""What ``helmetopt evaluate`` and ``helmetopt compare`` share: the ``--matrix`` option,
a helmet or design simulated over the test matrix, its expected concussions, and the
per-location bar plot, the strain summary (private to the command line)."""

import sys

from ..constants import HELMETS
from . import _cache, _progress
from ._common import fail, refuse_invalid

LOCATION_METRICS = ("mps95", "damage", "peak_angular_accel_rad_s2", "hic15")
"""Metrics of the per-location bar plot (``evaluate --plot``, ``compare --plot``)."""


def add_matrix_argument(parser) -> None:
    """``--matrix FILE.toml``: a user's own test matrix, read by
    :func:`helmetopt.scenarios.matrix.load_test_matrix` (shared by evaluate and compare)."""
    parser.add_argument(
        "--matrix",
        metavar="FILE.toml",
        help="own speeds, locations or geometry, in the layout of helmetopt/data/nfl_test_matrix.toml "
        "(default: that file's 24 tests)",
    )


def add_model_argument(parser, elsewhere: str | None = None) -> None:
    """``--model planar|3d``: which impactor model simulates the matrix (shared by
    evaluate, compare, sweep and optimize; :mod:`helmetopt.scenarios.impact_models`).
    Default planar; with ``elsewhere`` (where the model comes from when not given, in
    words for the help) its value is None when not given, so that the command can take
    the model from there (a design file's record, a config)."""
    from ..constants import IMPACT_MODELS

    parser.add_argument(
        "--model",
        choices=IMPACT_MODELS,
        default=IMPACT_MODELS[0] if elsewhere is None else None,
        help="impactor model: planar (the fast screening model) or 3d (rigid head, neck, shell and carriage, a "
        "liner of pad elements; docs/model.md section 16; about a minute per helmet to compile); default: "
        + ("planar" if elsewhere is None else elsewhere),
    )


LINER_3D_ONLY = "(a liner design is scored on the 3-D model only)"


def read_any_design(design_file: str):
    """A design file as it is: a liner design (:class:`~helmetopt.io.liner_design.LinerDesignFile`)
    or a per-location design (:class:`~helmetopt.io.design.DesignFile`), checked against its
    folder's run (:func:`~._runs.check_design_file`)."""
    from ._runs import read_checked_any_design

    return read_checked_any_design(design_file)


def is_liner(design) -> bool:
    """Whether a design read by :func:`read_any_design` is a liner design."""
    from ..io.liner_design import LinerDesignFile

    return isinstance(design, LinerDesignFile)


def models3d(helmet: str, design_file: str | None, matrix):
    """The matrix's tests as one batched 3-D model: ``helmet``'s liner, a liner design's
    dampers at their own positions (:func:`liner_models3d`), or a per-location design's
    dampers on the liner elements of their regions (:func:`design_models3d`). A location
    without 3-D geometry exits 2."""
    from ..scenarios.impact_models import Matrix3DModel

    if design_file is None:
        return Matrix3DModel.build(matrix, helmet).models
    design = read_any_design(design_file)
    if is_liner(design):
        return liner_models3d(design, matrix)
    return design_models3d(design.design_for(matrix.location_names), matrix)


def design_models3d(design, matrix):
    """A per-location design's (a :class:`~helmetopt.optimize.parameters.DamperDesign` on
    ``matrix``'s locations) dampers on the liner elements of their regions in the liquid
    helmet's shell (:class:`~helmetopt.scenarios.impact_models.Matrix3DModel`, as the
    optimiser scores a design); a location without 3-D geometry exits 2."""
    from ..scenarios.impact_models import DESIGN_SHELL, Matrix3DModel

    return Matrix3DModel.build(matrix, DESIGN_SHELL).with_pads(design.pads(matrix.location_index))


def liner_models3d(liner, matrix):
    """Every test of ``matrix`` with a liner design's dampers (a
    :class:`~helmetopt.io.liner_design.LinerDesignFile`) at their positions, in the liquid
    helmet's shell (:func:`~helmetopt.scenarios.impactor3d_liner.impactors3d_for_liner`).
    A mapped per-location design gives the model of :func:`design_models3d`, leaf for leaf."""
    from ..scenarios.impact_models import DESIGN_SHELL, require_3d_geometry
    from ..scenarios.impactor3d_build import load_impactor3d_data
    from ..scenarios.impactor3d_liner import impactors3d_for_liner, liner_shear

    data = load_impactor3d_data()
    require_3d_geometry(matrix, data, LINER_3D_ONLY)
    return impactors3d_for_liner(matrix, liner.liner.elements(*liner_shear(data)), DESIGN_SHELL, data)


def design_model(design_file: str) -> str | None:
    """The impactor model a design file was optimised on (its recorded config's
    ``[scenario] model``; None where it records none, as files written before the 3-D
    model; a liner design: ``3d``, the only model that simulates one); an unknown name
    exits 2."""
    from ..constants import IMPACT_MODELS

    design = read_any_design(design_file)
    if is_liner(design):
        return "3d"
    config = design.metadata.get("config")
    scenario = config.get("scenario") if isinstance(config, dict) else None
    model = scenario.get("model") if isinstance(scenario, dict) else None
    if model is not None and model not in IMPACT_MODELS:
        fail(f"design {design_file!r} records [scenario] model = {model!r}; choose one of: {', '.join(IMPACT_MODELS)}")
    return model


def resolved_model(given: str | None, design_file: str | None, command: str) -> tuple[str, str]:
    """``(model, source)``: ``--model`` if given, else the model ``design_file`` was
    optimised on (:func:`design_model`), else planar; ``source`` says which, and a line on
    stderr says so where a design's record decides or disagrees."""
    from ..constants import IMPACT_MODELS

    recorded = None if design_file is None else design_model(design_file)
    if design_file is not None and is_liner(read_any_design(design_file)):
        if given not in (None, "3d"):
            fail(
                f"{design_file} is a liner design, which only the 3-D model simulates: leave out --model {given} "
                "(or give --model 3d)"
            )
        return "3d", "liner design"
    if given is None:
        if recorded is None:
            return IMPACT_MODELS[0], "default"
        _progress.say(f"{command}: {design_file} was optimised on the {recorded} model: scoring it on that model")
        return recorded, "design file"
    if recorded is not None and recorded != given:
        _progress.say(f"{command}: {design_file} was optimised on the {recorded} model; scoring it on {given}")
    return given, "--model"


def metrics3d(helmet: str, design_file: str | None, matrix):
    """:func:`run_models3d` of the matrix's tests (:func:`models3d`), compiled once per helmet."""
    return run_models3d(models3d(helmet, design_file, matrix), matrix)


def run_models3d(models, matrix):
    """The 3-D model's per-test metrics of ``models`` (every test of ``matrix``, batched)
    by :data:`~helmetopt.scenarios.impactor3d_score.SOLVER_3D` as attributes named as
    MatrixMetrics' fields, with ``kinematics`` (the scored J211 records: one program for
    evaluate and its export) and ``element_stroke_m`` [tests, elements] (each liner
    element's peak stroke [m]): :func:`~helmetopt.scenarios.impactor3d_score.scored_fields3d`,
    one compiled program for every fluid-damper liner of a size (a liner design, a mapped
    per-location design, their closed-form starts) and a 3-D sweep's chunks of that size."""
    import types

    from ..scenarios.impactor3d_score import SOLVER_3D, scored_fields3d

    return types.SimpleNamespace(**scored_fields3d(models, matrix.speed_m_s, SOLVER_3D))


def _helmet_choice_metrics(matrix, pads, solver) -> dict:
    """The matrix's per-test metrics by name for a pad choice of helmets (the pads as
    data: :func:`helmetopt.scenarios.helmets.helmet_choice_pads`, or
    :func:`~helmetopt.scenarios.helmets.fitted_helmet_choice_pads` for a fit), so that one
    program scores every built-in helmet and every fit of their technologies; under
    ``kinematics`` the J211 records it scored (``evaluate --kinematics`` writes them)."""
    from ..scenarios.matrix import evaluate_matrix_records

    metrics, kinematics = evaluate_matrix_records(matrix, pads, solver)
    return _cache.fields(metrics) | {"kinematics": _cache.fields(kinematics)}


def _design_metrics(design, matrix):
    """A fluid-damper design's per-test metrics (attributes named as MatrixMetrics'
    fields), from the program that scores an optimisation's designs (the same
    reporting batch), so that ``optimize`` and ``evaluate --design`` share one compile."""
    import types

    from ..optimize.batches import MatrixBatch
    from ..optimize.objectives import evaluate_design
    from ..scenarios.matrix import MatrixMetrics

    metrics = evaluate_design(design, MatrixBatch(matrix).for_reporting())
    return types.SimpleNamespace(**{name: metrics[name] for name in MatrixMetrics.__dataclass_fields__})


def evaluate_helmet(helmet: str, design_file: str | None = None, matrix=None, model: str = "planar"):
    """``(matrix, metrics, score)`` of helmet ``helmet`` (a built-in name or a fit.json of
    fit-pad; or, with ``design_file``, of that fluid-damper design) over ``matrix`` (a
    TestMatrix; default the built-in 24 tests), simulated by impactor model ``model``
    (planar: the reporting solver; 3d: :data:`~helmetopt.scenarios.impactor3d_score.SOLVER_3D`).
    Exits with the solver-failure code if any test fails."""
    import jax.numpy as jnp

    from ..io.pad_fit_file import read_pad_fit
    from ..scenarios.helmets import fitted_helmet_choice_pads
    from ..scenarios.matrix import load_test_matrix
    from ..scenarios.scoring import score_helmet
    from ._runs import read_checked_design as read_design

    matrix = load_test_matrix() if matrix is None else matrix
    label = helmet if design_file is None else design_file
    read = None if design_file is None else read_any_design(design_file)
    if read is not None and is_liner(read):
        if model != "3d":
            fail(f"{design_file} is a liner design, which only the 3-D model simulates: give --model 3d")
        design = read.liner.regions  # its strokes bound the result checks
        from ..scenarios.impact_models import require_3d_geometry
        from ..scenarios.impactor3d_build import load_impactor3d_data

        # Before the simulation's progress line: a refusal is one line.
        require_3d_geometry(matrix, load_impactor3d_data(), LINER_3D_ONLY)
    else:
        design = None if read is None else read_design(design_file).design_for(matrix.location_names)
    fitted = read_pad_fit(helmet) if design_file is None and helmet not in HELMETS else None
    if fitted is not None:
        label = fitted.label()
    if model == "3d":
        if fitted is not None:
            fail(f"--model 3d takes a built-in helmet or a --design file, not the fit {helmet!r}: use --model planar")
        with _progress.phase(
            f"evaluate: simulating {label} on the {matrix.num_tests}-test matrix (3-D model)",
            compiles=f"evaluate-matrix3d-{'design' if design is not None else helmet}",
        ):
            metrics = metrics3d(helmet, design_file, matrix)
        check_matrix3d_result(matrix, metrics, label, design)
        return matrix, metrics, score_helmet(vars(metrics))
    built_in = design is None and fitted is None
    with _progress.phase(
        f"evaluate: simulating {label} on the {matrix.num_tests}-test matrix",
        # A stamp per program, so that a helmet not compiled yet says so.
        compiles="evaluate-matrix-design" if design is not None else BUILT_IN_STAMP,
    ):
        if fitted is not None:  # the built-in helmets' program, the fit in its technology's option
            values = {name: jnp.asarray(value) for name, value in fitted.values.items()}
            metrics = _helmet_choice(matrix, fitted_helmet_choice_pads(HELMETS, fitted.technology, values, matrix))
        elif built_in:  # the program of all five (evaluate_helmets'), compiled once for any of them
            metrics = _built_in_metrics(matrix, helmet)
        else:
            metrics = _design_metrics(design, matrix)
    check_matrix_result(matrix, vars(metrics), label, design)
    return matrix, metrics, score_helmet(vars(metrics))  # a namespace of the fields: score its mapping


BUILT_IN_STAMP = "evaluate-matrix-built-in"
"""The compile stamp (:func:`helmetopt.cli._progress.phase`) of :func:`_helmet_choice`'s
program, one for the five helmets and the fits."""


def _built_in_metrics(matrix, helmet: str):
    """The matrix's per-test metrics (a namespace) of built-in helmet ``helmet``, by the
    reporting solver, from the one program of every built-in helmet (a pad choice of
    :data:`~helmetopt.constants.HELMETS`, :func:`_helmet_choice`): ``evaluate``,
    ``compare``, the plots' reference helmets and optimize's report all score any of the
    five with one compile, where a program per helmet costs one each (the choice
    computes every option's pad force per step, a small part of a step's work)."""
    import jax.numpy as jnp

    from ..scenarios.helmets import helmet_choice_pads

    return _helmet_choice(matrix, helmet_choice_pads(HELMETS, jnp.asarray(HELMETS.index(helmet)), matrix))


def _helmet_choice(matrix, pads):
    """:func:`_helmet_choice_metrics` of a pad choice of :data:`~helmetopt.constants.HELMETS`
    by the reporting solver: one compiled program for the built-in helmets and the fits."""
    from ..scenarios.matrix import REPORTING_SOLVER

    return _cache.cached_jit("evaluate-helmet-choice", _helmet_choice_metrics)(matrix, pads, REPORTING_SOLVER)


def evaluate_helmets(helmets: tuple[str, ...], matrix) -> dict:
    """Helmet -> the matrix's per-test metrics (a namespace) for each built-in helmet of
    ``helmets``, simulated by the reporting solver from their one compiled program
    (:func:`_built_in_metrics`, which :func:`evaluate_helmet` uses too: the same
    numbers). Exits with the solver-failure code if any test fails."""
    out = {}
    with _progress.phase(f"simulating {', '.join(helmets)} on the {matrix.num_tests}-test matrix", BUILT_IN_STAMP):
        for helmet in helmets:
            out[helmet] = _built_in_metrics(matrix, helmet)
            check_matrix_result(matrix, vars(out[helmet]), helmet)
    return out


def _metric_names() -> list[str]:
    """:class:`~helmetopt.scenarios.matrix.MatrixMetrics`' fields, the metrics the result
    checks read (a scoring's output may carry records beside them)."""
    import dataclasses

    from ..scenarios.matrix import MatrixMetrics

    return [field.name for field in dataclasses.fields(MatrixMetrics)]


def check_matrix3d_result(matrix, metrics, label: str, design=None) -> None:
    """:func:`check_matrix_result` for the 3-D model: its ``stroke_used_m`` is the
    deepest liner element's, whose pad may be another region's, so the stroke rule takes
    the longest stroke of any location (the design's, else the matrix's)."""
    import numpy as np

    fields = {name: getattr(metrics, name) for name in _metric_names()}
    longest = float(np.max(np.asarray(matrix.max_stroke_m if design is None else design.max_stroke_m())))
    refuse_invalid(fields, matrix.test_labels(), label, max_stroke_m=longest, impact_energy_J=matrix.impact_energy_J())


def check_matrix_result(matrix, metrics: dict, label: str, design=None) -> None:
    """Exit 3 unless ``metrics`` of ``label`` over ``matrix`` pass the result checks
    (:func:`~._common.refuse_invalid`): the stroke of each test is its pad's (the
    ``design``'s stroke at the test's location, else the matrix's), the energy the
    ram's kinetic energy."""
    import numpy as np

    if design is None:
        strokes = np.asarray(matrix.max_stroke_m)
    else:
        strokes = np.asarray(design.max_stroke_m())[np.asarray(matrix.location_index)]
    # The metric fields, not the records beside them.
    names = _metric_names()
    fields = {name: value for name, value in metrics.items() if name in names}
    refuse_invalid(fields, matrix.test_labels(), label, max_stroke_m=strokes, impact_energy_J=matrix.impact_energy_J())


def expected_concussions(score) -> dict:
    """Risk function -> expected concussions over the tests, its 95 % band and source."""
    from ..metrics.risk import RISK_FUNCTIONS

    expected = {}
    for name, value in score.expected_concussions.items():
        band = None if value.lower is None else [value.lower, value.upper]
        expected[name] = {"expected": value.expected, "ci95": band, "source": RISK_FUNCTIONS[name].source}
    return expected


def labels(names: list[str]) -> list[str]:
    """The entries as given, a repeated one numbered (``beam``, ``beam (2)``)."""
    numbered = []
    for name in names:
        count = sum(1 for given in names[: len(numbered)] if given == name)
        numbered.append(name if count == 0 else f"{name} ({count + 1})")
    return numbered


def location_means(matrix, metrics) -> dict:
    """Each :data:`LOCATION_METRICS` metric averaged over the speeds of each location (one
    value per location, in ``matrix.location_names`` order)."""
    import numpy as np

    index = np.asarray(matrix.location_index)
    return {
        metric: np.array(
            [np.mean(np.asarray(getattr(metrics, metric))[index == k]) for k in range(len(matrix.location_names))]
        )
        for metric in LOCATION_METRICS
    }


def plot_locations(path, matrix, results: dict):
    """Per-location bars of each entry's metrics (``results``: label -> MatrixMetrics)
    at ``path``, its folder created if need be; returns ``path``."""
    import numpy as np

    from ..io.plots import plot_location_bars

    path.parent.mkdir(parents=True, exist_ok=True)
    ticks = [f"{name} ({region})" for name, region in zip(matrix.location_names, matrix.location_regions)]
    speeds = ", ".join(f"{v:g}" for v in np.unique(np.asarray(matrix.speed_m_s)))
    series = {label: location_means(matrix, metrics) for label, metrics in results.items()}
    plot_location_bars(
        path, ticks, series, list(LOCATION_METRICS), f"Mean over the speeds of each location ({speeds} m/s)"
    )
    return path


def strain_summary(metrics) -> dict:
    """Mean MPS95 and CSDM15 over the tests (the KTH-trained network) and how many tests'
    records lie outside its training spread."""
    import numpy as np

    flags = np.asarray(metrics.strain_out_of_distribution)
    return {
        "mean_mps95": float(np.mean(np.asarray(metrics.mps95))),
        "mean_csdm15": float(np.mean(np.asarray(metrics.csdm15))),
        "strain_out_of_distribution_tests": int(flags.sum()),
        "strain_max_abs_feature_z": float(np.max(np.asarray(metrics.strain_max_abs_feature_z))),
    }


def warn_strain_extrapolation(summary: dict, label: str) -> None:
    """One stderr line when some tests' strains extrapolate the network."""
    if summary["strain_out_of_distribution_tests"]:
        from ..metrics.strain import extrapolation_warning

        where = f"{summary['strain_out_of_distribution_tests']}/{summary['num_tests']} tests of {label}"
        print(extrapolation_warning(summary["strain_max_abs_feature_z"], where), file=sys.stderr)
