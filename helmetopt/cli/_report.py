"""What every report of a damper design shows beside its own matrix scores
(``optimize``, ``evaluate --design``, ``compare``): the conventional helmets' headline
numbers, as ``helmetopt evaluate --helmet`` computes them, and the design's
drop-certification margins, worst per location with PASS or FAIL (every drop in the
JSON)."""

import numpy as np

from . import _cache, _progress

KEPT_FOLDER = "helmetopt-results"
"""Subfolder of the cache's folder for kept numbers (JSON, never executed)."""
STANDARD_PROTOCOL = "the standard protocol (DropCertification.standard())"


TERM_LABELS = {
    "damage": "DAMAGE",
    "mps95": "MPS95",
    "csdm15": "CSDM15",
    "hic15": "HIC15",
    "combined_metric": "combined metric",
    "angular_acceleration": "peak alpha [rad/s^2]",
    "relative_displacement": "max brain-skull disp. [m]",
    "peak_force": "peak force [N]",
    "expected_concussions": "concussion risk per test",
    "stroke": "stroke [m]",
    "severity_index": "Gadd SI",
    "peak_linear_accel": "peak linear accel. [g]",
}
"""Objective term -> the quantity's name in the report, so that a term and the report
row of the same quantity read alike (``mean DAMAGE`` in both)."""


def objective_term_label(term: str, aggregate: str, risk_function: str = "") -> str:
    """``mean DAMAGE``, ``worst HIC15``; the mean Combined Metric is the report's
    ``combined metric`` (paper eq. 8 is that mean); the concussion term names its risk
    function (the report's ``E <risk function>`` rows sum that risk over the tests). A
    term on a named scenario (``certification.severity_index``) is labelled
    ``certification: mean Gadd SI``."""
    scenario, dot, plain = term.rpartition(".")
    if dot:
        # The exposure weights are the main scenario's: a named one's terms are means.
        mine = "mean" if aggregate == "exposure" else aggregate
        return f"{scenario}: {objective_term_label(plain, mine, risk_function)}"
    if term == "combined_metric" and aggregate == "mean":
        return TERM_LABELS[term]
    label = f"{aggregate} {TERM_LABELS.get(term, term)}"
    return f"{label} ({risk_function})" if term == "expected_concussions" and risk_function else label


def score_labels() -> dict[str, str]:
    """Score key -> its row name, the objective term's (``mean DAMAGE`` in both)."""
    return {
        objective_term_label("combined_metric", "mean"): "combined_metric",
        objective_term_label("damage", "mean"): "mean_damage",
        objective_term_label("mps95", "mean"): "mean_mps95",
        objective_term_label("angular_acceleration", "mean"): "mean_peak_angular_accel_rad_s2",
        objective_term_label("hic15", "mean"): "mean_hic15",
    }


def score_rows(scores: dict[str, dict]) -> list[str]:
    """Headline measures (:func:`helmetopt.optimize.study.headline_score`'s keys), one
    column per labelled score."""
    labels = list(scores)
    width = max(13, *(len(label) + 2 for label in labels))
    lines = ["    " + " " * 34 + "".join(f"{label:>{width}}" for label in labels)]
    for text, key in score_labels().items():
        lines.append(f"    {text:<34}" + "".join(f"{scores[label][key]:{width}.5g}" for label in labels))
    for name in scores[labels[0]]["expected_concussions"]:
        values = "".join(f"{scores[label]['expected_concussions'][name]:{width}.4g}" for label in labels)
        lines.append(f"    {'E ' + name:<34}" + values)
    return lines


def conventional_scores(matrix, model: str = "planar") -> dict[str, dict]:
    """Helmet -> headline score of each conventional helmet (foam, cone, air, beam) on
    ``matrix``, by :func:`helmetopt.cli.evaluate.evaluate_helmet` (the reporting
    solver) on impactor model ``model`` (the 3-D model: a program per helmet). With the
    cache on, the numbers are kept in its folder after the first run
    (:func:`kept_path`): they depend on the matrix and the code only, and four loaded
    programs still cost ~40 s of simulation on a busy two-core machine."""
    import json

    path = kept_path(matrix, model)
    if path is not None:
        from .. import _programs

        data = _programs.read_owned(path)
        if data is not None:
            try:
                scores = json.loads(data)
            except (UnicodeDecodeError, ValueError):  # a broken file: computed again below
                scores = None
            if isinstance(scores, dict):
                _progress.say(f"conventional helmets: their scores on this matrix, kept from an earlier run ({path})")
                return scores
    scores = score_conventional_helmets(matrix, model)
    if path is not None:
        from .. import _programs

        _programs.write_file(path, json.dumps(scores).encode())
    return scores


def score_conventional_helmets(matrix, model: str = "planar") -> dict[str, dict]:
    """:func:`conventional_scores` computed afresh."""
    from ..optimize.study import headline_score
    from ..scenarios.helmets import CONVENTIONAL_HELMETS
    from ._matrix import evaluate_helmet, evaluate_helmets

    if model == "planar":
        metrics = evaluate_helmets(CONVENTIONAL_HELMETS, matrix)
    else:
        metrics = {helmet: evaluate_helmet(helmet, matrix=matrix, model=model)[1] for helmet in CONVENTIONAL_HELMETS}
    return {helmet: headline_score(vars(metrics[helmet])) for helmet in CONVENTIONAL_HELMETS}


def kept_path(matrix, model: str = "planar"):
    """Where the conventional helmets' scores on ``matrix`` by impactor model ``model``
    are kept: in the cache's folder (None when it is off), named by the key of a stored
    program (helmetopt's code and data, the libraries' versions, the matrix's and
    solver's structure and shapes) and a hash of the matrix's values."""
    folder = _cache.active_folder()
    if folder is None:
        return None
    import hashlib

    import equinox as eqx
    import jax

    from .. import _programs
    from ..scenarios.impactor3d_score import SOLVER_3D
    from ..scenarios.matrix import REPORTING_SOLVER

    solver = REPORTING_SOLVER if model == "planar" else SOLVER_3D
    dynamic, static = eqx.partition((matrix, solver), eqx.is_array)
    leaves, treedef = jax.tree.flatten(dynamic)
    name = "conventional-helmets" if model == "planar" else f"conventional-helmets-{model}"
    key = _programs.program_key(name, treedef, static, leaves)
    if key is None:
        return None
    values = hashlib.sha256(b"".join(np.asarray(leaf).tobytes() for leaf in leaves)).hexdigest()[:16]
    return folder / KEPT_FOLDER / f"{key}-{values}.json"


def recorded_config(metadata: dict):
    """The config a design file records (``config``), or None where it has none or one
    this helmetopt does not read."""
    from .._validate import InputError
    from ..io.config import config_from_dict

    table = metadata.get("config")
    if not isinstance(table, dict):
        return None
    try:
        return config_from_dict(_applicable(table))
    except (InputError, TypeError, ValueError, AttributeError):
        return None


def _applicable(recorded: dict) -> dict:
    """The keys of a recorded config (``Config.as_dict()``: every key, the inapplicable
    ones too) that its scenario reads, as a TOML table would give them; its matrix file
    is left out (the certification and the closed form do not read it, and its path was
    the run's)."""
    from ..io.config import MATRIX_ONLY, SCENARIO_KEYS

    table = {
        section: {key: value for key, value in values.items() if value is not None}
        for section, values in recorded.items()
        if isinstance(values, dict)
    }
    scenario = table.get("scenario", {})
    kind = scenario.get("kind", "matrix")
    scenario = {key: value for key, value in scenario.items() if key in SCENARIO_KEYS.get(kind, ()) and key != "matrix"}
    if scenario.get("head", "rigid") != "rigid":
        scenario.pop("rigid_mass_kg", None)
    table["scenario"] = scenario
    if "certification" in (table.get("scenarios") or {}):  # its heads and speeds replace these
        for key in ("certification_heads", "certification_speeds_m_s"):
            table.get("constraints", {}).pop(key, None)
    if kind != "matrix":
        for section, keys in MATRIX_ONLY.items():
            values = table.get(section, {})
            table[section] = {} if keys is None else {key: v for key, v in values.items() if key not in keys}
    return table


def recorded_protocol(metadata: dict):
    """``(protocol, source)``: the drop certification a design file's recorded config
    names (``[constraints] certification_*``), else the standard protocol."""
    from ..scenarios.certification import DropCertification

    config = recorded_config(metadata)
    protocol = None if config is None else config.certification()
    if protocol is not None:
        return protocol, "the protocol of the design's recorded config ([constraints] certification_*)"
    return DropCertification.standard(), STANDARD_PROTOCOL


def closed_form_design(metadata: dict, matrix):
    """The closed-form start (paper eq. 7 at the knots, one schedule for every location)
    that ``optimize`` writes as closed_form.json, for a design file's recorded config
    (the built-in one if it has none), on ``matrix``'s locations."""
    import dataclasses

    from ..io.config import load_config
    from ..optimize.batches import MatrixBatch
    from ..optimize.problem import design_head_mass_kg, initial_design

    config = recorded_config(metadata) or load_config(None)
    d = dataclasses.replace(config.design, initial="closed_form", per_region=False)
    return initial_design(d, MatrixBatch(matrix), design_head_mass_kg(config.scenario))


def certification_report(certification, design, location_names, source: str = STANDARD_PROTOCOL) -> dict:
    """Every certification drop of ``design`` (its Severity Index, peak acceleration and
    verdict against every limit of ``certification``) and, per location, the worst over
    the speeds and heads; JSON-ready."""
    from ..optimize.constraints import certification_metrics
    from ..scenarios.certification import CERTIFICATION_SOLVER
    from ..scenarios.result_checks import NEWTON_RESIDUAL_LIMIT

    drops = certification_metrics(certification, design)
    ratios = np.max(np.stack([np.asarray(r) for r in certification.margins(drops).values()]), axis=0)
    # A drop passes only on a solve that succeeded and converged (the result checks' rules).
    solved = np.asarray(drops.solver_succeeded) & (np.asarray(drops.newton_residual) <= NEWTON_RESIDUAL_LIMIT)
    passed = (ratios <= 1.0) & solved
    si, accel = np.asarray(drops.severity_index), np.asarray(drops.peak_linear_accel_g)
    speeds = certification.speeds_m_s.tolist()
    where = [(head, loc, speed) for head in certification.head_names for loc in location_names for speed in speeds]
    rows = [
        {
            "drop": label,
            "head": head,
            "location": loc,
            "speed_m_s": speed,
            "severity_index": float(si[i]),
            "peak_linear_accel_g": float(accel[i]),
            "passed": bool(passed[i]),
        }
        for i, (label, (head, loc, speed)) in enumerate(zip(certification.labels(location_names), where))
    ]
    locations = []
    for loc in location_names:
        mine = [row for row in rows if row["location"] == loc]
        worst = max(mine, key=lambda row: row["severity_index"])
        locations.append(
            {
                "location": loc,
                "max_severity_index": worst["severity_index"],
                "max_peak_linear_accel_g": max(row["peak_linear_accel_g"] for row in mine),
                "worst_drop": worst["drop"],
                "passed": all(row["passed"] for row in mine),
            }
        )
    limit = certification.severity_index_limit
    accel_limit = certification.peak_accel_limit_g
    return {
        "protocol": {
            "source": source,
            "heads": list(certification.head_names),
            "speeds_m_s": speeds,
            "severity_index_limit": None if limit is None else float(limit),
            "peak_accel_limit_g": None if accel_limit is None else float(accel_limit),
        },
        "solver": CERTIFICATION_SOLVER.record(),
        "passed": all(row["passed"] for row in rows),
        "locations": locations,
        "drops": rows,
    }


def design_certification(design_file: str, command: str) -> dict:
    """:func:`certification_report` of a design file, with the protocol its recorded
    config names (or the standard one); a liner design's by :func:`liner_certification`."""
    from ..io.design import read_design
    from ..io.liner_design import LinerDesignFile, read_any_design

    liner = read_any_design(design_file)
    if isinstance(liner, LinerDesignFile):
        return liner_certification(liner, command)
    record = read_design(design_file)
    certification, source = recorded_protocol(record.metadata)
    drops = certification.num_drops(len(record.location_names))
    with _progress.phase(f"{command}: drop certification of {design_file} ({drops} drops)"):
        return certification_report(certification, record.design, record.location_names, source)


def _limits_text(protocol: dict) -> str:
    limits = []
    if protocol["severity_index_limit"] is not None:
        limits.append(f"Gadd SI <= {protocol['severity_index_limit']:g}")
    if protocol["peak_accel_limit_g"] is not None:
        limits.append(f"peak accel <= {protocol['peak_accel_limit_g']:g} g")
    return " and ".join(limits)


def certification_rows(reports: dict[str, dict]) -> list[str]:
    """The compact table: per location the largest Severity Index over the speeds and
    heads with PASS or FAIL, one column per labelled report (same protocol and locations)."""
    labels = list(reports)
    first = reports[labels[0]]
    protocol = first["protocol"]
    width = max(16, *(len(label) + 2 for label in labels))
    speeds = ", ".join(f"{v:.2f}" for v in protocol["speeds_m_s"])
    lines = [
        f"  drop certification ({_limits_text(protocol)}; heads {', '.join(protocol['heads'])} at {speeds} m/s; "
        f"{protocol['source']}; {first['solver']['name']}):",
        f"    {'largest SI over speeds and heads':<37}" + "".join(f"{label:>{width}}" for label in labels),
    ]
    for k, location in enumerate(first["locations"]):
        cells = []
        for label in labels:
            row = reports[label]["locations"][k]
            cells.append(f"{row['max_severity_index']:.0f} {'PASS' if row['passed'] else 'FAIL'}")
        lines.append(f"    {location['location']:<37}" + "".join(f"{cell:>{width}}" for cell in cells))
    cells = []
    for label in labels:
        failed = sum(not row["passed"] for row in reports[label]["drops"])
        total = len(reports[label]["drops"])
        cells.append(f"all {total} PASS" if not failed else f"{failed}/{total} FAIL")
    lines.append(f"    {'every drop':<37}" + "".join(f"{cell:>{width}}" for cell in cells))
    return lines


def held_out_rows(validation: dict, design_label: str) -> list[str]:
    """The held-out table of an optimisation's ``validation`` record (its random impacts
    scored for the design, labelled ``design_label``, and its closed-form start)."""
    final, closed = validation["designs"]["final"], validation["designs"]["closed_form"]
    risks = final["expected_concussions_per_1000_impacts"]
    # Whole names, so that no two rows read alike (the risk functions share prefixes).
    width = max([29, *(len(f"concussions/1000 {name}") for name in risks)])
    heading = f"held out ({validation['samples']} random impacts, seed {validation['seed']}):"
    lines = [
        f"  {heading:<{width + 4}} {design_label:>9}  closed form",
        f"    {'mean DAMAGE':<{width}} {final['metrics']['damage']['mean']:9.4f}  "
        f"{closed['metrics']['damage']['mean']:11.4f}",
        f"    {'mean MPS95':<{width}} {final['metrics']['mps95']['mean']:9.4f}  "
        f"{closed['metrics']['mps95']['mean']:11.4f}",
    ]
    for name, value in risks.items():
        other = closed["expected_concussions_per_1000_impacts"][name]
        lines.append(f"    {'concussions/1000 ' + name:<{width}} {value:9.3f}  {other:11.3f}")
    return lines


def recorded_held_out(metadata: dict) -> dict | None:
    """The held-out set a design file's optimisation scored (its ``validation`` record,
    with how to reproduce it), or None when the run had none."""
    validation = metadata.get("validation")
    if not isinstance(validation, dict) or not isinstance(validation.get("designs"), dict):
        return None
    command = (
        f"helmetopt sweep --design FILE --samples {validation['samples']} --seed {validation['seed']} "
        f"--chunk {validation['chunk']}"
    )
    if validation.get("model", "planar") != "planar":  # helmetopt sweep simulates the planar model only
        recorded = f"recorded by the optimize run that wrote the design, on the {validation['model']} model"
        return validation | {"source": recorded}
    return validation | {"source": f"recorded by the optimize run that wrote the design; `{command}` recomputes it"}


def liner_certification(liner, command: str) -> dict:
    """:func:`certification_report` of a liner design (a
    :class:`~helmetopt.io.liner_design.LinerDesignFile`), one row per region: each
    region's damper carrying its share ``A_e / A_engaged`` of each protocol head, as
    ``drop --damper`` drops it (:meth:`~helmetopt.optimize.liner_design.LinerDesign.drop_dampers`:
    the region's damper at k_h / share under the whole head, the same accelerations);
    the protocol the liner's recorded config names, or the standard one."""
    from ..io.liner_design import damper_share

    certification, source = recorded_protocol(liner.metadata)
    share = damper_share()
    drops = certification.num_drops(len(liner.region_names))
    with _progress.phase(f"{command}: drop certification of {liner.source}'s regions ({drops} drops)"):
        report = certification_report(certification, liner.liner.drop_dampers(share), liner.region_names, source)
    return report | {
        "dampers": f"each region's damper carrying its share A_e / A_engaged = {share:.4g} of the head (rows: regions)"
    }
