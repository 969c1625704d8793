"""``import helmetopt`` picks XLA:CPU's LLVM emitters (helmetopt/_xla_flags.py) unless the
user's ``XLA_FLAGS`` names that flag, and keeps every other flag the user set."""

import os
import subprocess
import sys

import pytest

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
