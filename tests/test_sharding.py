"""Sharded evaluation over two (emulated) devices equals the unsplit evaluation.

The device count is fixed when JAX starts, so the check runs in a fresh interpreter
with ``XLA_FLAGS=--xla_force_host_platform_device_count=2``; the unsplit evaluation runs
in the same interpreter on one of its devices, with the batch sharding switched off
(:func:`helmetopt.parallel.batch_sharding` giving none), so one interpreter start and
one import serve both.

The impacts run on the fixed-step RK4 solver, not the default exponential DIRK: the
split is :func:`helmetopt.parallel.map_batch`'s whatever the solver, and the explicit
method's program (no Newton solves, no Jacobians to transpose) compiles in about half
the time, twice over here (split, then unsplit).
"""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import equinox as eqx, jax, jax.flatten_util, numpy as np
    import helmetopt
    from helmetopt import parallel
    from helmetopt.scenarios.helmets import helmet_pads
    from helmetopt.scenarios.matrix import evaluate_matrix, load_test_matrix
    from helmetopt.solvers import FixedStepRK4Solver

    matrix = load_test_matrix()
    pads = helmet_pads("liquid", matrix)
    solver = FixedStepRK4Solver(duration_s=0.03, num_samples=301, steps_per_sample=16)

    def objective(p):
        metrics = evaluate_matrix(matrix, p, solver)
        return metrics.smooth_damage.mean(), metrics

    def evaluated():
        # The metrics and the objective's gradient from one compiled program.
        (_, metrics), gradient = eqx.filter_jit(eqx.filter_value_and_grad(objective, has_aux=True))(pads)
        return {
            "gradient": np.asarray(jax.flatten_util.ravel_pytree(eqx.filter(gradient, eqx.is_array))[0]).tolist(),
            "output_devices": len(metrics.hic15.sharding.device_set),
            "hic15": np.asarray(metrics.hic15).tolist(),
            "damage": np.asarray(metrics.damage).tolist(),
            "max_relative_displacement_m": np.asarray(metrics.max_relative_displacement_m).tolist(),
        }

    sharded = evaluated()
    # The same program unsplit: no batch sharding, and no trace kept from the split one.
    parallel.batch_sharding = lambda: None
    jax.clear_caches()
    print(json.dumps({"devices": jax.device_count(), "sharded": sharded, "single": evaluated()}))
    """
)


def _run(device_count: int) -> dict:
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={device_count}"}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_device_sharding_matches_one_device():
    run = _run(2)
    single, sharded = run["single"], run["sharded"]
    assert run["devices"] == 2
    assert sharded["output_devices"] == 2 and single["output_devices"] == 1  # the work really was split, then not
    # Same arithmetic, but XLA may vectorise a differently shaped batch differently:
    # round-off, amplified over 4800 steps, reaches ~7e-14 (with the DIRK's 1200 stiff
    # Newton steps, 2e-11).
    for key in ["hic15", "damage", "max_relative_displacement_m"]:
        np.testing.assert_allclose(sharded[key], single[key], rtol=1e-9)
    # The design objective's gradient too (reverse mode through the split batch). The
    # round-off above reaches its smallest entries amplified (seen: 3e-9; through the
    # DIRK's stiff, nearly singular Newton Jacobians, 5e-8); 1e-6 is still far inside the
    # 1e-5 at which gradients meet finite differences.
    np.testing.assert_allclose(
        sharded["gradient"], single["gradient"], rtol=1e-6, atol=1e-12 * np.max(np.abs(single["gradient"]))
    )
