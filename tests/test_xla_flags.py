"""``import helmetopt`` picks XLA:CPU's LLVM emitters (helmetopt/_xla_flags.py) unless the
user's ``XLA_FLAGS`` names that flag, and keeps every other flag the user set; the suite's
own optimisation level (tests/conftest.py) moves a drop's numbers by round-off only."""

import json
import os
import subprocess
import sys

import pytest
from conftest import SUITE_OPTIMIZATION_FLAG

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
def test_the_suite_s_optimisation_level_moves_a_drop_by_round_off_only(capsys):
    """The suite compiles at XLA's optimisation level 0 (tests/conftest.py), its users at
    the default. The same drop here and in a fresh interpreter at the users' level: every
    number it reports agrees to 1e-12 relative (seen: 3e-14, in the time the impact's
    event ends; the adaptive solve accepts the same steps), so the level changes the
    machine code's round-off, not the model, and the suite's tolerances, set for
    round-off, hold at both."""
    assert f"{SUITE_OPTIMIZATION_FLAG}=0" in os.environ["XLA_FLAGS"]
    env = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    at_users_level = subprocess.Popen(
        [sys.executable, "-m", "helmetopt", *DROP], env={**env, "HELMETOPT_NO_CACHE": "1"}, stdout=subprocess.PIPE
    )
    assert main(DROP) == 0
    suite = _numbers(json.loads(capsys.readouterr().out))
    out, _ = at_users_level.communicate(timeout=300)
    assert at_users_level.returncode == 0
    users = _numbers(json.loads(out))
    assert suite.keys() == users.keys() and {"peak_force_N", "hic15", "energy_J.residual"} <= suite.keys()
    for name, value in users.items():
        assert suite[name] == pytest.approx(value, rel=1e-12, abs=1e-12 * abs(users["energy_J.initial"])), name


def _numbers(report: dict, prefix: str = "") -> dict[str, float]:
    """Every float of a ``--json`` report, by its dotted key."""
    numbers = {}
    for key, value in report.items():
        if isinstance(value, dict):
            numbers |= _numbers(value, f"{prefix}{key}.")
        elif isinstance(value, float):
            numbers[f"{prefix}{key}"] = value
    return numbers
