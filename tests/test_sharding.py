"""Sharded evaluation over two (emulated) devices equals the unsplit evaluation.

The device count is fixed when JAX starts, so the split evaluation runs in a fresh
interpreter with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``. The unsplit one
is tests/matrix_program.py's program in this process, which test_matrix and test_strain
run (one SHARED_COMPILES group): the same code on the same inputs, so the interpreter
compiles the split program alone.

The impacts run on the fixed-step RK4 solver, not the default exponential DIRK: the
split is :func:`helmetopt.parallel.map_batch`'s whatever the solver, and the explicit
method's program (no Newton solves, no Jacobians to transpose) compiles in about half
the time.
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import equinox as eqx
import jax
import jax.flatten_util
import matrix_program
import numpy as np
import pytest

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import equinox as eqx, jax, jax.flatten_util, jax.numpy as jnp, numpy as np
    import helmetopt
    import matrix_program

    matrix, pads = matrix_program.matrix_and_pads()
    # The metrics and the objective's gradient from one compiled program.
    (_, metrics), gradient = matrix_program.program(pads, jnp.asarray(matrix_program.weights()), matrix)
    print(json.dumps({
        "devices": jax.device_count(),
        "output_devices": len(metrics.hic15.sharding.device_set),
        "gradient": np.asarray(jax.flatten_util.ravel_pytree(eqx.filter(gradient, eqx.is_array))[0]).tolist(),
        "hic15": np.asarray(metrics.hic15).tolist(),
        "damage": np.asarray(metrics.damage).tolist(),
        "max_relative_displacement_m": np.asarray(metrics.max_relative_displacement_m).tolist(),
    }))
    """
)


def _run(device_count: int) -> dict:
    # The suite's other flags too (tests/xla_level.py): the same machine code as this process's.
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={device_count}"
    env = {**os.environ, "XLA_FLAGS": flags.strip()}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), str(root / "tests"), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_device_sharding_matches_one_device():
    sharded = _run(2)
    (_, metrics), gradient = matrix_program.evaluated()
    single = {
        "gradient": np.asarray(jax.flatten_util.ravel_pytree(eqx.filter(gradient, eqx.is_array))[0]),
        "output_devices": len(metrics.hic15.sharding.device_set),
        **{key: np.asarray(getattr(metrics, key)) for key in ("hic15", "damage", "max_relative_displacement_m")},
    }
    assert sharded["devices"] == 2
    assert sharded["output_devices"] == 2 and single["output_devices"] == 1  # the work really was split, then not
    # Same arithmetic, but XLA may vectorise a differently shaped batch differently:
    # round-off, amplified over 4800 steps, reaches ~7e-14 (with the DIRK's 1200 stiff
    # Newton steps, 2e-11).
    for key in ["hic15", "damage", "max_relative_displacement_m"]:
        np.testing.assert_allclose(sharded[key], single[key], rtol=1e-9)
    # The design objective's gradient too (reverse mode through the split batch), in
    # every pad parameter of every test. The round-off above reaches its smallest
    # entries amplified (seen: 3e-9; through the DIRK's stiff, nearly singular Newton
    # Jacobians, 5e-8); 1e-6 is still far inside the 1e-5 at which gradients meet
    # finite differences.
    np.testing.assert_allclose(
        sharded["gradient"], single["gradient"], rtol=1e-6, atol=1e-12 * np.max(np.abs(single["gradient"]))
    )
