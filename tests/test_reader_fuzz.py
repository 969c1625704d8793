"""Property tests of the file readers: whatever bytes or JSON values a user hands them,
the CSV and design readers answer with a value or a one-line InputError, never another
exception (which the CLI would show as a traceback)."""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helmetopt import InputError
from helmetopt.io.design import design_from_record, read_design
from helmetopt.io.signals import read_signal_csv

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

HEADER = b"time_s,ax_g,ay_g,az_g,wx_rad_s,wy_rad_s,wz_rad_s\n"
cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**400), 10**400).map(str),
    st.sampled_from(["", " ", "nan", "-inf", "1e300", "1e-300", "0x10", "1,5", '"', "\ufeff", "\x00"]),
    st.text(max_size=5),
)
row = st.lists(cell, min_size=0, max_size=9).map(lambda cells: ",".join(cells).encode("utf-8", "surrogatepass"))


def _one_line(error: InputError) -> None:
    assert str(error) and "\n" not in str(error)


@FUZZ
@given(rows=st.lists(row, max_size=8), junk=st.binary(max_size=40), header=st.booleans())
def test_signal_csv_reader_never_raises_anything_but_input_error(tmp_path, rows, junk, header):
    path = tmp_path / "record.csv"
    path.write_bytes((HEADER if header else b"") + b"\n".join(rows) + junk)
    try:
        signal = read_signal_csv(path)
    except InputError as error:
        _one_line(error)
    else:
        assert signal.time_s.size >= 3


json_value = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**30), 10**30),
        st.text(max_size=4),
    ),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=3), inner, max_size=3)),
    max_leaves=12,
)
VALID = {
    "knot_stroke_m": [0.0, 0.01, 0.02, 0.04],
    "area_m2": [4e-5, 3e-5, 2e-5, 1e-6],
    "k_h": 1.7e-6,
    "max_stroke_m": 0.04,
}
KEYS = [*VALID, "location_names", "region_index", "stroke_bounds_m", "piston_area_m2", "format", "config"]


@FUZZ
@given(changes=st.dictionaries(st.sampled_from(KEYS), json_value, min_size=1, max_size=3))
def test_design_reader_never_raises_anything_but_input_error(changes):
    """A valid design with one to three keys replaced by arbitrary JSON values."""
    record = json.loads(json.dumps({**VALID, **changes}))
    try:
        design_from_record(record, "fuzz.json")
    except InputError as error:
        _one_line(error)


@FUZZ
@given(content=st.binary(max_size=200))
def test_design_file_of_random_bytes_is_an_input_error(tmp_path, content):
    path = tmp_path / "design.json"
    path.write_bytes(content)
    try:
        read_design(path)
    except InputError as error:
        _one_line(error)
