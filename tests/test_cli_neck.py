"""``helmetopt neck-certification``: one JSON object per run, corridors checked, plot."""

import json

import pytest

from helmetopt.cli.main import main

KEYS = {
    "mode",
    "pendulum_speed_m_s",
    "peak_rotation_deg",
    "peak_rotation_time_s",
    "peak_moment_N_m",
    "peak_moment_time_s",
    "corridor",
    "inside_corridor",
}


@pytest.mark.parametrize("mode, speed", [("flexion", 7.01), ("extension", 6.07)])
def test_json_reports_a_run_inside_the_corridor(mode, speed, capsys, tmp_path):
    plot = tmp_path / "neck.png"
    assert main(["neck-certification", "--mode", mode, "--json", "--plot", str(plot)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert KEYS <= set(payload)
    assert payload["mode"] == mode and payload["pendulum_speed_m_s"] == speed
    assert payload["inside_corridor"] is True
    low, high = payload["corridor"]["peak_rotation_deg"]
    assert low <= payload["peak_rotation_deg"] <= high
    assert "572.33" in payload["corridor"]["source"]
    assert plot.stat().st_size > 10_000


def test_plot_into_a_missing_folder_is_a_one_line_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["neck-certification", "--plot", str(tmp_path / "missing" / "neck.png")])
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
