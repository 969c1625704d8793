"""``import helmetopt`` picks XLA:CPU's LLVM emitters (helmetopt/_xla_flags.py) unless the
user's ``XLA_FLAGS`` names that flag, and keeps every other flag the user set."""

import json
import os
import subprocess
import sys

import pytest
from conftest import SUITE_OPTIMIZATION_FLAG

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


DROP = ["-m", "helmetopt", "drop", "--head", "rigid", "--pad", "liquid", "--stroke", "0.04", "--speed", "5.5"]
"""A rigid head onto the constant-force fluid damper at 5.5 m/s: ``helmetopt drop``'s
adaptive solve, its HIC and its energy balance, as a user runs them."""


@pytest.mark.slow
def test_the_suite_s_optimisation_level_moves_a_drop_by_round_off_only():
    """The suite compiles at XLA's optimisation level 0 (tests/conftest.py), its users at
    the default. The same drop at both, in two fresh interpreters at once: every number
    it reports agrees to 1e-12 relative (seen: 3e-14, in the duration an event ends; the
    adaptive solve's accepted steps are the same), so the level changes the machine code's
    round-off, not the model, and the suite's tolerances, set for round-off, hold at both."""
    env = {key: value for key, value in os.environ.items() if key != "XLA_FLAGS"}
    env["HELMETOPT_NO_CACHE"] = "1"
    levels = {"suite": f"{SUITE_OPTIMIZATION_FLAG}=0", "users": ""}
    runs = {
        name: subprocess.Popen(
            [sys.executable, *DROP, "--json"], env={**env, "XLA_FLAGS": flags}, stdout=subprocess.PIPE, text=True
        )
        for name, flags in levels.items()
    }
    reports = {name: json.loads(run.communicate(timeout=300)[0]) for name, run in runs.items()}
    assert all(run.returncode == 0 for run in runs.values())
    suite, users = (_numbers(reports[name]) for name in levels)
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
