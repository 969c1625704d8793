"""Out-of-range numeric flags stop at parsing with one line and exit 2 (nothing runs)."""

import pytest

from helmetopt.cli import main


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["sweep", "--samples", "1e300"], "expected a whole number in 1..1000000000, got 1e300"),
        (["sweep", "--samples", "10", "--chunk", "2.5"], "expected a whole number"),
        (["sweep", "--samples", "10", "--seed", "-1"], "seed must be in 0..4294967295, got -1"),
        (["sweep", "--samples", "10", "--seed", "x"], "seed must be a whole number, got 'x'"),
        (["sweep", "--samples", "10", "--speed-log-sd", "1e300"], "is not a plausible log-speed standard deviation"),
        (["sweep", "--samples", "10", "--speed-log-sd", "1e-300"], "is not a plausible log-speed standard deviation"),
        (
            ["ocp", "--direction", "ap", "--speed", "5", "--stroke", "0.04", "--nodes", "100000"],
            "nodes must be in 1..2000, got 100000",
        ),
    ],
)
def test_out_of_range_flags_exit_2_with_one_line(capsys, argv, fragment):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.startswith("helmetopt: error: ") and err.count("\n") == 1
    assert fragment in err


@pytest.mark.parametrize("kind", ["folder", "binary"])
def test_unreadable_config_exits_2_naming_the_file(tmp_path, capsys, kind):
    config = tmp_path / "config.toml"
    if kind == "folder":
        config.mkdir()
    else:
        config.write_bytes(b"\xff\xfe\x00\x01binary")
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--config", str(config), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    named = (
        f"config file {str(config)!r} is a folder" if kind == "folder" else f"cannot read config file {str(config)!r}"
    )
    assert exit_.value.code == 2 and err.count("\n") == 1 and named in err
    assert not (tmp_path / "out").exists()
