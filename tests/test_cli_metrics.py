"""``helmetopt metrics`` in-process: values of a known pulse, filtering, bad input."""

import json

import numpy as np
import pytest

from helmetopt.cli import main

SAMPLE_RATE_HZ = 10_000.0
HALF_SINE_HIC15 = 414.6  # 100 g, 10 ms half-sine (docs/model.md section 6)


def write_record(tmp_path, angular=True, time_s=None, name="record.csv"):
    """100 g half-sine on x (10 ms); 20 rad/s half-sine on y (20 ms) if ``angular``."""
    time_s = np.arange(401) / SAMPLE_RATE_HZ if time_s is None else time_s
    accel = np.where(time_s <= 0.010, 100.0 * np.sin(np.pi * time_s / 0.010), 0.0)
    omega = np.where(time_s <= 0.020, 20.0 * np.sin(np.pi * time_s / 0.020), 0.0)
    header = "time_s,ax_g,ay_g,az_g" + (",wx_rad_s,wy_rad_s,wz_rad_s" if angular else "")
    lines = [header]
    for t, a, w in zip(time_s, accel, omega):
        lines.append(f"{t:.7f},{a:.17g},0,0" + (f",0,{w:.17g},0" if angular else ""))
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def run_json(argv, capsys):
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_json_of_a_known_pulse(tmp_path, capsys):
    result = run_json(["metrics", "--csv", write_record(tmp_path)], capsys)
    assert result["peak_linear_accel_g"] == pytest.approx(100.0, rel=1e-12)
    assert result["hic15"] == pytest.approx(HALF_SINE_HIC15, rel=1e-3)
    assert result["hic36"] == pytest.approx(result["hic15"], rel=1e-12)  # the pulse fits in 15 ms
    assert result["peak_angular_velocity_rad_s"] == pytest.approx(20.0, rel=1e-12)
    # The peak is at t = 0, where the one-sided difference gives 20 sin(pi h / 0.02) / h
    # (within (pi h / 0.02)^2 / 6 = 4e-5 of the true 20 pi / 0.02).
    step = 1 / SAMPLE_RATE_HZ
    assert result["peak_angular_accel_rad_s2"] == pytest.approx(20 * np.sin(np.pi * step / 0.020) / step, rel=1e-9)
    assert result["bric"] == pytest.approx(20.0 / 56.45, rel=1e-12)
    assert 0 < result["damage"] < 1
    assert result["concussion_risk"]["takhounts2013_bric_ais2"]["ci95"] is None
    lower, upper = result["concussion_risk"]["rowson_duma2013_hic15"]["ci95"]
    assert lower < result["concussion_risk"]["rowson_duma2013_hic15"]["probability"] < upper


def test_linear_only_record_has_no_rotational_keys(tmp_path, capsys):
    result = run_json(["metrics", "--csv", write_record(tmp_path, angular=False)], capsys)
    assert {"hic15", "hic36", "peak_linear_accel_g"} <= result.keys()
    assert "bric" not in result and "damage" not in result
    assert set(result["concussion_risk"]) == {"rowson_duma2013_linear", "rowson_duma2013_hic15"}


def test_cfc_filtering_keeps_a_slow_pulse_and_is_reported(tmp_path, capsys):
    path = write_record(tmp_path)
    raw = run_json(["metrics", "--csv", path], capsys)
    filtered = run_json(["metrics", "--csv", path, "--cfc", "1000"], capsys)
    assert filtered["cfc_class"] == 1000 and filtered["angular_velocity_cfc_class"] == 60
    # A 50 Hz half-sine is in the CFC1000 passband; CFC60 (design 125 Hz) trims the
    # 25 Hz angular pulse by a little, never raising it.
    assert filtered["hic15"] == pytest.approx(raw["hic15"], rel=1e-3)
    assert 0.97 * raw["peak_angular_velocity_rad_s"] < filtered["peak_angular_velocity_rad_s"]
    assert filtered["peak_angular_velocity_rad_s"] <= raw["peak_angular_velocity_rad_s"]


def test_text_summary(tmp_path, capsys):
    assert main(["metrics", "--csv", write_record(tmp_path, angular=False)]) == 0
    out = capsys.readouterr().out
    assert "HIC15 / HIC36" in out and "100.00 g" in out


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--cfc", "100"], "invalid choice"),
        (["--cfc", "1000"], "Nyquist"),
    ],
)
def test_bad_options_exit_2_without_traceback(tmp_path, capsys, extra, message):
    slow = np.arange(60) / 2000.0  # 2 kHz: too slow for CFC1000 (design 2077.5 Hz)
    with pytest.raises(SystemExit) as exit_info:
        main(["metrics", "--csv", write_record(tmp_path, time_s=slow)] + extra)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_missing_and_non_uniform_files_exit_2(tmp_path, capsys):
    for path, message in [
        (str(tmp_path / "absent.csv"), "not found"),
        (
            write_record(tmp_path, time_s=np.concatenate([np.arange(50), 50.5 + np.arange(50)]) / SAMPLE_RATE_HZ),
            "not uniform",
        ),
    ]:
        with pytest.raises(SystemExit) as exit_info:
            main(["metrics", "--csv", path])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert message in err and err.startswith("helmetopt: error:") and err.count("\n") == 1


def _write_columns(path, columns: dict):
    names = list(columns)
    table = np.column_stack([columns[name] for name in names])
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(f"{v:.17g}" for v in row) for row in table) + "\n")
    return str(path)


def _example_record(impact=1):
    from pathlib import Path

    with np.load(Path(__file__).parent / "data" / "kth_mlhm_example.npz") as data:
        t, w, a = (data[f"impact{impact}_{name}"] for name in ("t_s", "ang_vel_rad_s", "ang_acc_rad_s2"))
    return t, w, a


def test_brain_strain_of_a_record_with_angular_acceleration_is_the_network_s(tmp_path, capsys):
    """The authors' worked example 1 as a CSV with its own alpha columns: the command's
    MPS95 and CSDM15 are the network's on that record, flagged as it is (|z| 11 > 10)."""
    from helmetopt.metrics.strain import KTHStrainNetwork

    t, w, a = _example_record()
    columns = {"time_s": t, "ax_g": 0 * t, "ay_g": 0 * t, "az_g": 0 * t}
    columns |= {f"w{axis}_rad_s": w[:, i] for i, axis in enumerate("xyz")}
    columns |= {f"alpha{axis}_rad_s2": a[:, i] for i, axis in enumerate("xyz")}
    assert main(["metrics", "--csv", _write_columns(tmp_path / "example.csv", columns), "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    expected = KTHStrainNetwork.shipped()(t, w, a)
    assert result["angular_accel_source"] == "measured"
    assert result["mps95"] == pytest.approx(float(expected.mps95), rel=1e-12)
    assert result["mps95"] == pytest.approx(0.23002, abs=5e-6)  # the authors' figure for this record
    assert result["csdm15"] == pytest.approx(float(expected.csdm15), rel=1e-12)
    assert result["strain_out_of_distribution"] is True
    assert "extrapolate the strain network" in captured.err and captured.err.count("\n") == 1


def test_brain_strain_without_alpha_columns_differentiates_the_angular_velocity(tmp_path, capsys):
    from helmetopt.metrics.kinematics import angular_acceleration
    from helmetopt.metrics.strain import KTHStrainNetwork

    path = write_record(tmp_path)
    result = run_json(["metrics", "--csv", path], capsys)
    t = np.arange(401) / SAMPLE_RATE_HZ
    w = np.c_[0 * t, np.where(t <= 0.020, 20.0 * np.sin(np.pi * t / 0.020), 0.0), 0 * t]
    expected = KTHStrainNetwork.shipped()(t, w, angular_acceleration(t, w))
    assert result["angular_accel_source"] == "differentiated angular velocity"
    assert result["mps95"] == pytest.approx(float(expected.mps95), rel=1e-9)
    assert 0 < result["mps95"] < 1


@pytest.mark.parametrize(
    "drop, message",
    [
        (("alphaz_rad_s2",), "angular acceleration needs all of"),
        (("wx_rad_s", "wy_rad_s", "wz_rad_s"), "need the angular velocity ones"),
    ],
)
def test_incomplete_angular_acceleration_columns_are_one_line(tmp_path, capsys, drop, message):
    t = np.arange(50) / SAMPLE_RATE_HZ
    names = ["time_s", "ax_g", "ay_g", "az_g", "wx_rad_s", "wy_rad_s", "wz_rad_s"]
    names += ["alphax_rad_s2", "alphay_rad_s2", "alphaz_rad_s2"]
    columns = {name: (t if name == "time_s" else 0 * t) for name in names if name not in drop}
    with pytest.raises(SystemExit) as exit_info:
        main(["metrics", "--csv", _write_columns(tmp_path / "bad.csv", columns)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
