"""Every field of every input file's schema, walked with a value below its range, above
it and of the wrong type: the file's reader refuses each with one line naming the field
(drive the readers directly; one CLI case per file checks exit 2). Then the structure of
a file (nesting, digits, size, devices), contradictory fields, runs that can do nothing,
and names that would inject text into a keyword deck. No case compiles: the readers
refuse before any simulation is built."""

import copy
import json
import tomllib

import numpy as np
import pytest
from cli_errors import exit_2_one_line

from helmetopt._errors import InputError
from helmetopt._schema import MAX_DEPTH, MAX_DIGITS, Bound, Field, check_structure, parse_json, parse_toml
from helmetopt.data_files import builtin_text
from helmetopt.io import drop_csv, signals
from helmetopt.io.config import config_from_dict
from helmetopt.io.config_schema import (
    CONFIG_SCHEMA,
    check_config_table,
    reference_markdown,
    reference_rows,
    refuse_no_op,
)
from helmetopt.io.design import DESIGN_SCHEMA, design_from_record, read_design
from helmetopt.io.lsdyna import keyword_text
from helmetopt.io.lsdyna_drop import prediction_csv_text
from helmetopt.optimize.settings import DesignSettings, ObjectiveSettings, StudySettings
from helmetopt.scenarios.matrix_schema import MATRIX_SCHEMA, check_matrix_tables

DESIGN = {
    "knot_stroke_m": [0.0, 0.01, 0.02, 0.04],
    "area_m2": [4e-5, 3e-5, 2e-5, 1e-6],
    "k_h": 1.7e-6,
    "max_stroke_m": 0.04,
}
MATRIX = tomllib.loads(builtin_text("nfl_test_matrix.toml"))


def hostile_values(field: Field):
    """(label, value) below the range, above it, and of the wrong type."""
    if field.kind == "any":
        return  # free metadata (a configuration echo's other keys)
    wrong = 1.5 if field.kind in ("str", "identifier") else "x"
    yield "wrong type", wrong
    bound = field.bound
    if bound is None:
        return
    integer = field.kind == "int"
    below = bound.low - 1 if integer else bound.low - max(abs(bound.low), 1e-30) * 0.5
    if bound.low_open:
        below = bound.low
    above = bound.high + 1 if integer else bound.high * 2 + 1
    for label, value in (("below", below), ("above", above)):
        if bound.off is not None and value == bound.off:
            continue
        yield label, value


def put(field: Field, value):
    """``value`` as the field holds it: in a list for list fields, a table for tables
    (a string stands for a table itself: the wrong type)."""
    if field.kind == "table" and not isinstance(value, str):
        return {field.choices[0] if field.choices else "x": value}
    if field.many is not None:
        least = max(field.many[0], 1)
        return [value] * least
    return value


def _walk(table, path=()):
    for field in table.fields:
        yield (*path, table.name), field
    for sub in table.tables:
        yield from _walk(sub, (*path, table.name))


def _cases(schema):
    return [
        pytest.param(path, field, label, value, id=f"{'.'.join(path[1:] + (field.name,))}-{label}")
        for path, field in _walk(schema)
        for label, value in hostile_values(field)
    ]


def assert_one_line_naming(error: InputError, name: str) -> None:
    text = str(error)
    assert "\n" not in text and name in text, text


@pytest.mark.parametrize("path, field, label, value", _cases(DESIGN_SCHEMA))
def test_every_design_field_is_typed_and_bounded(path, field, label, value):
    record = copy.deepcopy(DESIGN)
    target = record
    for name in path[1:]:
        target = target.setdefault(name, {})
    if field.kind == "array" and field.name in ("knot_stroke_m", "area_m2"):
        value = [value, value]
    target[field.name] = put(field, value)
    with pytest.raises(InputError) as error:
        design_from_record(record, "d.json")
    assert_one_line_naming(error.value, field.name)


def _matrix_target(data, path):
    target = data
    for name in path[1:]:
        target = target[name][0] if isinstance(target[name], list) else target[name]
    return target


@pytest.mark.parametrize("path, field, label, value", _cases(MATRIX_SCHEMA))
def test_every_matrix_field_is_typed_and_bounded(path, field, label, value):
    data = copy.deepcopy(MATRIX)
    _matrix_target(data, path)[field.name] = put(field, value)
    with pytest.raises(InputError) as error:
        check_matrix_tables(data, "m.toml")
    assert_one_line_naming(error.value, field.name)


@pytest.mark.parametrize("path, field, label, value", _cases(CONFIG_SCHEMA))
def test_every_config_field_is_typed_and_bounded(path, field, label, value):
    table = {path[1]: {field.name: put(field, value)}}
    with pytest.raises(InputError) as error:
        config_from_dict(table)
    assert_one_line_naming(error.value, f"[{path[1]}] {field.name}")


def _signal_rows(step_s=1e-4, cell=None, column="ax_g"):
    header = "time_s,ax_g,ay_g,az_g,wx_rad_s,wy_rad_s,wz_rad_s,alphax_rad_s2,alphay_rad_s2,alphaz_rad_s2"
    rows = [[f"{i * step_s!r}"] + ["1.0"] * 9 for i in range(8)]
    if cell is not None:
        rows[4][header.split(",").index(column)] = cell
    return "\n".join([header, *(",".join(r) for r in rows)]) + "\n"


def _signal_cells():
    for name in ("time_s", "ax_g", "wx_rad_s", "alphax_rad_s2"):
        bound = signals.signal_column(name).bound
        for label, value in (("below", f"{bound.low * 2 - 1:g}"), ("above", f"{bound.high * 2 + 1:g}"), ("text", "x")):
            yield pytest.param(name, value, id=f"{name}-{label}")


@pytest.mark.parametrize("column, cell", list(_signal_cells()))
def test_every_metrics_csv_column_is_bounded(tmp_path, column, cell):
    path = tmp_path / "r.csv"
    path.write_text(_signal_rows(cell=cell, column=column))
    with pytest.raises(InputError) as error:
        signals.read_signal_csv(path)
    assert_one_line_naming(error.value, f"column {column}")


@pytest.mark.parametrize("step_s", [signals.SAMPLE_INTERVAL.low / 10, signals.SAMPLE_INTERVAL.high * 10])
def test_a_metrics_csv_sample_interval_out_of_range_is_refused(tmp_path, step_s):
    path = tmp_path / "r.csv"
    path.write_text(_signal_rows(step_s=step_s))
    with pytest.raises(InputError, match="sample interval .* is outside"):
        signals.read_signal_csv(path)


@pytest.mark.parametrize("column", drop_csv.COLUMNS)
@pytest.mark.parametrize("cell", ["-1e10", "1e10", "x"])
def test_every_fit_pad_csv_column_is_bounded(tmp_path, column, cell):
    rows = [[f"{i * 1e-4!r}", "1.0", "1.0"] for i in range(10)]
    rows[5][drop_csv.COLUMNS.index(column)] = cell
    path = tmp_path / "d.csv"
    path.write_text("\n".join([",".join(drop_csv.COLUMNS), *(",".join(r) for r in rows)]) + "\n")
    with pytest.raises(InputError) as error:
        drop_csv.read_drop_csv(path)
    assert_one_line_naming(error.value, f"column {column}")


@pytest.mark.parametrize("step_s", [1e-12, 1.0])
def test_a_fit_pad_sample_interval_out_of_range_is_refused(step_s):
    with pytest.raises(InputError, match="sample interval .* is outside"):
        drop_csv.require_sample_interval("d.csv", np.arange(10) * step_s)


def test_cli_refuses_one_field_of_each_file(tmp_path, capsys):
    design = tmp_path / "d.json"
    design.write_text(json.dumps({**DESIGN, "piston_area_m2": 1e300}))
    err = exit_2_one_line(capsys, ["export-lsdyna", str(design), "-o", str(tmp_path / "d.k")])
    assert "piston_area_m2 = 1e+300 is outside" in err
    matrix = tmp_path / "m.toml"
    matrix.write_text(
        builtin_text("nfl_test_matrix.toml").replace("base_eccentricity_m = 0.04", "base_eccentricity_m = 1e6")
    )
    err = exit_2_one_line(capsys, ["evaluate", "--helmet", "foam", "--matrix", str(matrix)])
    assert "base_eccentricity_m = 1e+06 is outside" in err
    config = tmp_path / "c.toml"
    config.write_text("[robust]\nseed = -1\n")
    err = exit_2_one_line(capsys, ["optimize", "--config", str(config), "--out", str(tmp_path / "o")])
    assert "[robust] seed = -1 is outside [0, 4294967295]" in err
    record = tmp_path / "r.csv"
    record.write_text(_signal_rows(step_s=1e-12))
    assert "sample interval 1e-12 s" in exit_2_one_line(capsys, ["metrics", "--csv", str(record)])
    drop = tmp_path / "drop.csv"
    drop.write_text("time_s,accel_m_s2,force_N\n" + "".join(f"{i * 1e-4!r},1,1e300\n" for i in range(10)))
    argv = ["fit-pad", str(drop), "--pad", "foam", "--speed", "3", "--stroke", "0.02"]
    assert "column force_N: 1e300 is outside" in exit_2_one_line(capsys, argv)


# --- structure ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, syntax, fragment",
    [
        ("[" * 100_000, "json", "nests 100000 levels deep"),
        ('{"a": ' + "1" * 5001 + "}", "json", r"5001\+ digits"),
        ("a = " + "[" * 3000 + "]" * 3000, "toml", "nests 3000 levels deep"),
        ("a = " + "1" * 5001, "toml", r"5001\+ digits"),
    ],
)
def test_deep_nesting_and_long_integers_are_refused_before_parsing(text, syntax, fragment):
    with pytest.raises(InputError, match=fragment):
        (parse_json if syntax == "json" else parse_toml)(text, "f")


def test_structure_limits_leave_strings_and_real_files_alone():
    check_structure('a = "' + "[" * (MAX_DEPTH + 5) + "1" * (MAX_DIGITS + 5) + '" # [[[[', "f", "toml")
    check_structure(builtin_text("nfl_test_matrix.toml"), "f", "toml")
    check_structure(json.dumps({"x": [[[1.2345678901234567e-300]]], "s": "{" * 99}), "f", "json")


def test_only_regular_files_of_bounded_size_are_read(tmp_path, capsys):
    with pytest.raises(InputError, match="not a regular file"):
        read_design("/dev/zero")
    with pytest.raises(InputError, match="is a folder"):
        read_design(tmp_path)
    with pytest.raises(InputError, match="not a regular file"):
        signals.read_signal_csv("/dev/zero")
    config = tmp_path / "c.toml"
    config.write_text('[design]\ninit = "/dev/zero"\n')
    argv = ["optimize", "--config", str(config), "--out", str(tmp_path / "o")]
    assert "design file '/dev/zero' is not a regular file" in exit_2_one_line(capsys, argv)


@pytest.mark.parametrize("echo", [None, [], "x"])
def test_a_config_echo_that_is_not_a_table_is_refused(echo):
    for record in ({**DESIGN, "config": echo}, {**DESIGN, "config": {"design": echo}}):
        with pytest.raises(InputError, match="must be a table"):
            design_from_record(record, "d.json")


def test_unknown_keys_are_refused_with_the_nearest_name():
    with pytest.raises(InputError, match="'max_stroke' is unknown; did you mean 'max_stroke_m'"):
        design_from_record({**DESIGN, "max_stroke": 0.04}, "d.json")
    with pytest.raises(InputError, match="did you mean 'num_knots'"):
        check_config_table({"design": {"num_knot": 8}})
    data = copy.deepcopy(MATRIX)
    data["rig"]["ram_mass"] = 14.2
    with pytest.raises(InputError, match="did you mean 'ram_mass_kg'"):
        check_matrix_tables(data, "m.toml")
    # A design file's metadata is free, unless it is a near-miss of a design key.
    assert design_from_record({**DESIGN, "objective_final": 1.0}, "d.json").metadata == {"objective_final": 1.0}


# --- contradictions and runs that do nothing ------------------------------------------------


def test_stroke_bounds_that_contradict_the_stroke_name_both_values():
    with pytest.raises(InputError, match=r"stroke_bounds_m = \[0.041, 0.05\] contradicts max_stroke_m = 0.04"):
        design_from_record({**DESIGN, "stroke_bounds_m": [0.041, 0.05]}, "d.json")
    echo = {"design": {"min_stroke_m": 0.035, "max_stroke_m": 0.04}}
    record = {**DESIGN, "stroke_bounds_m": [0.03, 0.045], "config": echo}
    with pytest.raises(InputError, match=r"\[0.03, 0.045\] contradicts config.design .* = \[0.035, 0.04\]"):
        design_from_record(record, "d.json")
    # The case: an absurd upper bound turned the 0.04 m stroke into 0.039 m.
    with pytest.raises(InputError, match=r"stroke_bounds_m\[1\] = 1e\+308 is outside"):
        design_from_record({**DESIGN, "stroke_bounds_m": [0.039, 1e308]}, "d.json")
    kept = design_from_record({**DESIGN, "stroke_bounds_m": [0.035, 0.045]}, "d.json").design
    assert float(kept.max_stroke_m()[0]) == pytest.approx(0.04, rel=1e-12)


@pytest.mark.parametrize(
    "settings, fragment",
    [
        (StudySettings(objective=ObjectiveSettings(terms={"hic15": 0.0})), "all weighted 0"),
        (StudySettings(design=DesignSettings(train=())), "train is empty"),
        (
            StudySettings(design=DesignSettings(train=("stroke",), min_stroke_m=0.04, max_stroke_m=0.04)),
            "the stroke is fixed",
        ),
        (
            StudySettings(objective=ObjectiveSettings(aggregate="exposure", location_weights=(0.0,) * 8)),
            "location_weights are all 0",
        ),
    ],
)
def test_runs_that_can_do_nothing_are_refused(settings, fragment):
    with pytest.raises(InputError, match=fragment):
        refuse_no_op(settings)


def test_the_config_reader_refuses_a_run_that_does_nothing():
    with pytest.raises(InputError, match=r"terms = \{'hic15': 0.0\} are all weighted 0"):
        config_from_dict({"objective": {"terms": {"hic15": 0.0}}})
    with pytest.raises(InputError, match="train is empty"):
        config_from_dict({"design": {"train": []}})


def test_the_default_run_does_something():
    refuse_no_op(StudySettings())


# --- text into other formats ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["A\n*INCLUDE", "a b", "../x", "", "é", "x" * 33])
def test_names_that_reach_other_formats_are_identifiers(name):
    with pytest.raises(InputError, match="letters, digits"):
        design_from_record({**DESIGN, "location_names": [name]}, "d.json")
    data = copy.deepcopy(MATRIX)
    data["location"][0]["name"] = name
    with pytest.raises(InputError, match="letters, digits"):
        check_matrix_tables(data, "m.toml")
    location = design_from_record(DESIGN).locations()[0]
    with pytest.raises(InputError, match="letters, digits"):
        keyword_text([{**location, "name": name}])


def test_deck_lines_stay_within_80_columns_with_the_longest_name():
    location = {**design_from_record(DESIGN).locations()[0], "name": "x" * 32}
    named = [line for line in keyword_text([location]).splitlines() if "x" * 32 in line]
    assert len(named) == 2 and max(len(line) for line in named) <= 80, named  # the comment and the part title


def test_deck_and_csv_writers_refuse_values_they_cannot_represent():
    location = design_from_record(DESIGN).locations()[0]
    with pytest.raises(InputError, match="location all: inf is not a number LS-DYNA can read"):
        keyword_text([{**location, "piston_area_m2": float("inf")}])
    history = {name: np.array([0.0, np.nan]) for name in ("time_s", "stroke_m", "force_N", "head_accel_g")}
    with pytest.raises(InputError, match="time_s is nan at row 1; the simulation failed"):
        prediction_csv_text(history)


def test_the_configuration_reference_lists_the_schema_ranges():
    """docs/configuration.md carries the rows :func:`reference_rows` makes (one place
    for the fact: regenerate the table from the schema when a range changes)."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "configuration.md").read_text()
    assert reference_markdown() in doc, "regenerate: python -m helmetopt.io.config_schema"
    assert all(row in doc for row in reference_rows())


def test_bounds_know_their_basis():
    with pytest.raises(ValueError, match="physical or numeric"):
        Bound(0, 1, "m", "because", "")
