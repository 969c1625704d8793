"""``import helmetopt`` picks XLA:CPU's LLVM emitters (helmetopt/_xla_flags.py) unless the
user's ``XLA_FLAGS`` names that flag, and keeps every other flag the user set; the suite's
own optimisation level (tests/xla_level.py) moves a drop's numbers by round-off only."""

import json
import os
import subprocess
import sys

import pytest
from xla_level import at_the_suite_level, without_the_level

from helmetopt.cli import main

PRINT_FLAGS = "import os, helmetopt; print(os.environ.get('XLA_FLAGS', ''))"


def _flags_after_import(xla_flags: str | None) -> str:
    env = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    if xla_flags is not None:
        env["XLA_FLAGS"] = xla_flags
    done = subprocess.run([sys.executable, "-c", PRINT_FLAGS], env=env, capture_output=True, text=True, check=True)
    return done.stdout.strip()


@pytest.mark.parametrize(
    "given, expected",
    [
        (None, "--xla_cpu_use_fusion_emitters=false"),
        (
            "--xla_force_host_platform_device_count=2",
            "--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=false",
        ),
        ("--xla_cpu_use_fusion_emitters=true", "--xla_cpu_use_fusion_emitters=true"),
    ],
)
def test_the_package_sets_the_emitter_flag_unless_the_user_named_it(given, expected):
    assert _flags_after_import(given) == expected


DROP = ["drop", "--head", "rigid", "--pad", "liquid", "--stroke", "0.04", "--speed", "5.5", "--json"]
"""A rigid head onto the constant-force fluid damper at 5.5 m/s: ``helmetopt drop``'s
adaptive solve, its HIC and its energy balance, as a user runs them (this worker runs
tests/test_cli_drop.py too, whose drops share the compiled program: conftest.SHARED_COMPILES)."""


@pytest.mark.slow
@pytest.mark.skipif(not at_the_suite_level(), reason="the suite runs at another XLA level (XLA_FLAGS names one)")
def test_the_suite_s_optimisation_level_moves_a_drop_by_round_off_only(capsys):
    """The suite compiles at XLA's optimisation level 0 (tests/xla_level.py), its users at
    XLA's default. The same drop here and in a fresh interpreter at the users' level (the
    other flags kept): each number it reports agrees to 1e-12 relative (seen: 3e-14, in
    the time the impact's event ends), an energy to 1e-12 of the impact's, and each flag
    exactly, so the level changes the machine code's round-off on this drop, not the
    model. (Where round-off is amplified, as in an adaptive design study's gradient, the
    levels differ more: tests/xla_level.py.)"""
    env = {**os.environ, "XLA_FLAGS": without_the_level(os.environ["XLA_FLAGS"]), "HELMETOPT_NO_CACHE": "1"}
    at_users_level = subprocess.Popen([sys.executable, "-m", "helmetopt", *DROP], env=env, stdout=subprocess.PIPE)
    try:
        assert main(DROP) == 0
        suite = _values(json.loads(capsys.readouterr().out))
        out, _ = at_users_level.communicate(timeout=300)
    finally:
        at_users_level.kill()
    assert at_users_level.returncode == 0
    users = _values(json.loads(out))
    assert (
        suite.keys() == users.keys() and {"peak_force_N", "hic15", "energy_J.residual", "bottomed_out"} <= suite.keys()
    )
    impact_energy_J = users["energy_J.initial"]
    for name, value in users.items():
        if isinstance(value, bool):
            assert suite[name] == value, name
        else:
            floor = 1e-12 * impact_energy_J if name.startswith("energy_J.") else 0
            assert suite[name] == pytest.approx(value, rel=1e-12, abs=floor), name


def _values(report: dict, prefix: str = "") -> dict[str, float | bool]:
    """Every float and flag of a ``--json`` report, by its dotted key."""
    values = {}
    for key, value in report.items():
        if isinstance(value, dict):
            values |= _values(value, f"{prefix}{key}.")
        elif isinstance(value, float | bool):
            values[f"{prefix}{key}"] = value
    return values
