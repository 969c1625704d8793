"""Measured-signal CSV reader: values and one-line errors that name the fault."""

import numpy as np
import pytest

import helmetopt  # noqa: F401
from helmetopt._validate import InputError
from helmetopt.io.signals import read_signal_csv

HEADER = "time_s,ax_g,ay_g,az_g"
ROWS = ["0.000,1,2,3", "0.001,4,5,6", "0.002,7,8,9"]


def write(tmp_path, lines, name="record.csv"):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_reads_linear_only_record(tmp_path):
    signal = read_signal_csv(write(tmp_path, [HEADER, *ROWS, ""]))
    np.testing.assert_array_equal(signal.time_s, [0.0, 0.001, 0.002])
    np.testing.assert_array_equal(signal.linear_accel_g, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert signal.angular_velocity_rad_s is None


def test_reads_angular_velocity_in_any_column_order_and_ignores_extras(tmp_path):
    lines = [
        "wz_rad_s, time_s, note, ax_g, ay_g, az_g, wx_rad_s, wy_rad_s",
        "3,0.0,a,1,0,0,1,2",
        "6,0.0001,b,2,0,0,4,5",
        "9,0.0002,c,3,0,0,7,8",
    ]
    signal = read_signal_csv(write(tmp_path, lines))
    np.testing.assert_array_equal(signal.angular_velocity_rad_s, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(signal.linear_accel_g[:, 0], [1, 2, 3])


@pytest.mark.parametrize(
    "lines, message",
    [
        (
            ["time_s,ax_g,az_g", "0,1,2", "0.001,1,2", "0.002,1,2"],
            r"missing column\(s\) ay_g; required: time_s, ax_g, ay_g, az_g",
        ),
        ([HEADER + ",wx_rad_s", "0,1,2,3,4", "1e-3,1,2,3,4", "2e-3,1,2,3,4"], "missing wy_rad_s, wz_rad_s"),
        (
            [HEADER, "0,1,2,3", "0.001,1e300,2,3", "0.002,1,2,3"],
            r"line 3, column ax_g: 1e300 is outside \[-100000, 100000\]",
        ),
        ([HEADER, "0,1,2,3", "0.001,1,2,3,4", "0.002,1,2,3"], "line 3 has 5 fields, the header 4"),
        ([HEADER, "0,1,2,3", "1,1,2,3", "2,1,2,3", "3,1,2,3"], r"sample interval 1 s is outside \[1e-07"),
        ([HEADER, "0,1,2,3", "0.001,1,2,3", "0.0021,1,2,3", "0.003,1,2,3"], r"line 4: sampling is not uniform"),
        ([HEADER, "0,1,2,3", "0.001,1,nan,3", "0.002,1,2,3"], "line 3, column ay_g: 'nan' is not a finite number"),
        ([HEADER, "0,1,2,3", "0.001,1,2,abc", "0.002,1,2,3"], "line 3, column az_g: 'abc' is not a finite number"),
        ([HEADER, "0,1,2,3", "0.001,1,2", "0.002,1,2,3"], "line 3, column az_g: '' is not a finite number"),
        ([HEADER, *ROWS, "0.002,1,2,3"], "line 5: time_s 0.002 is not after the previous time 0.002"),
        (
            [HEADER, "0.0,1,2,3", "0.002,1,2,3", "0.001,1,2,3"],
            "line 4: time_s 0.001 is not after the previous time 0.002",
        ),
        ([HEADER, *ROWS[:2]], r"2 data row\(s\); at least 3 are needed"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, lines, message):
    with pytest.raises(InputError, match=message) as error:
        read_signal_csv(write(tmp_path, lines))
    assert "\n" not in str(error.value)


def test_a_byte_order_mark_is_skipped(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes(("\ufeff" + "\n".join([HEADER, *ROWS]) + "\n").encode("utf-8"))
    np.testing.assert_array_equal(read_signal_csv(path).time_s, [0.0, 0.001, 0.002])


def test_missing_file_is_named(tmp_path):
    with pytest.raises(InputError, match="absent.csv' not found"):
        read_signal_csv(tmp_path / "absent.csv")


def test_both_record_readers_share_one_reader_and_its_errors(tmp_path):
    from helmetopt.io.drop_csv import read_drop_csv

    kinematics = write(tmp_path, [HEADER, "0,1,2,3", "0.001,1,2,abc", "0.002,1,2,3"])
    with pytest.raises(InputError, match=r"line 3, column az_g: 'abc' is not a finite number"):
        read_signal_csv(kinematics)
    drop = tmp_path / "drop.csv"
    drop.write_bytes(("\ufeff time_s ,accel_m_s2,force_N\n" + "0,1,abc\n" * 9).encode())
    with pytest.raises(InputError, match=r"line 2, column force_N: 'abc' is not a finite number"):
        read_drop_csv(drop)
    with pytest.raises(InputError, match="drop-test file '.*absent.csv' not found; give the path of a CSV file"):
        read_drop_csv(tmp_path / "absent.csv")


def test_a_large_record_is_read_in_chunks_with_its_size_time_and_progress(tmp_path, monkeypatch):
    """Chunks of 7 rows (so that chunk edges fall inside the record, with a blank line
    and a bad row past them) give the same arrays as one chunk; a file over the large
    size says its size and expected time up front, then its progress, then its time."""
    from helmetopt.io import csv_table

    rows = [f"{i * 1e-4!r},{float(np.sin(i))!r},{i % 5},{-i}" for i in range(50)]
    path = write(tmp_path, [HEADER, *rows[:20], "", *rows[20:]])
    whole = read_signal_csv(path)
    monkeypatch.setattr(csv_table, "CHUNK_ROWS", 7)
    monkeypatch.setattr(csv_table, "LARGE_BYTES", 0)
    monkeypatch.setattr(csv_table, "PROGRESS_EVERY_S", 0.0)
    lines = []
    chunked = read_signal_csv(path, lines.append)
    np.testing.assert_array_equal(chunked.time_s, whole.time_s)
    np.testing.assert_array_equal(chunked.linear_accel_g, whole.linear_accel_g)
    assert whole.time_s.size == 50
    assert lines[0].startswith(f"reading {path}: 0 MiB, expect about 0 s"), lines
    assert any(line.startswith(f"reading {path}: ") and "%, line" in line for line in lines[1:-1]), lines
    assert lines[-1].startswith(f"read {path} in ")
    bad = write(tmp_path, [HEADER, *rows[:30], "0.003,x,1,1", *rows[31:]], "bad.csv")
    with pytest.raises(InputError, match="line 32, column ax_g: 'x' is not a finite number"):
        read_signal_csv(bad)
