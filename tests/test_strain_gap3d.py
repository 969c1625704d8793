"""The mechanism switches of experiments/strain_gap3d.py do what they say (no solve: one
evaluation of the right-hand side each)."""

import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import strain_gap3d  # noqa: E402

from helmetopt.models.rigid_body import RotationState, TranslationState  # noqa: E402
from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data  # noqa: E402
from helmetopt.scenarios.matrix import load_test_matrix  # noqa: E402

TEST = 17  # location F at 9.3 m/s: a shell strike, off the CG line


@pytest.fixture(scope="module")
def setup():
    matrix = load_test_matrix()
    data = load_impactor3d_data()
    return matrix, data, impactor3d_for_test(matrix, TEST, "liquid", data)


def _moving_state(model):
    """A state in free flight with every body moving and the liner deflected, the ram
    held clear of the shell."""
    y = model.initial_state(0.0, ram_gap_m=0.05)
    y = eqx.tree_at(
        lambda s: s.skull, y, TranslationState(jnp.array([0.004, -0.002, 0.001]), jnp.array([1.0, 0.5, -0.3]))
    )
    y = eqx.tree_at(
        lambda s: s.brain, y, TranslationState(jnp.array([0.0045, -0.002, 0.001]), jnp.array([1.1, 0.4, -0.2]))
    )
    q = y.head_rotation.orientation
    spin = RotationState(q, jnp.array([3.0, -20.0, 7.0]))
    return eqx.tree_at(lambda s: s.head_rotation, y, spin)


@eqx.filter_jit
def _evaluated(model, y, turned):
    """The loads at ``y`` and at ``turned``, the rate at ``y`` and the angular momentum
    with its rate of change along it: one compiled program (op by op, the right-hand
    side compiles some hundreds of small programs)."""
    loads = model._loads(y)
    rate = model.rate(y, loads)
    return loads, model._loads(turned), rate, jax.jvp(model.angular_momentum_kg_m2_s, (y,), (rate,))


def test_mechanism_switches_do_what_they_say(setup):
    matrix, data, model = setup
    # Shell rotation off: the shell's own rotation state is ignored (a different one
    # changes no load), it gets no rotation rate, and the total angular momentum about
    # the origin (the shell's spin on the head's inertia) is constant under the
    # internal loads in free flight: the shell's torque went to the head.
    free = eqx.tree_at(
        lambda m: (m.carriage_free_translation, m.carriage_free_rotation), model, (jnp.ones(3), jnp.asarray(1.0))
    )
    locked = strain_gap3d.locked(free)
    y = _moving_state(locked)
    turned = eqx.tree_at(lambda s: s.shell.rotation.angular_velocity_rad_s, y, jnp.array([50.0, 0.0, 0.0]))
    loads, loads_turned, rate, (momentum, change) = _evaluated(locked, y, turned)
    for key in ("head_torque_N_m", "skull_force_N", "liner_normal_N"):
        np.testing.assert_allclose(loads_turned[key], loads[key], rtol=1e-12, atol=1e-12)
    assert float(jnp.max(jnp.abs(loads["liner_normal_N"]))) > 10.0  # the liner is loaded
    assert float(jnp.max(jnp.abs(rate.shell.rotation.angular_velocity_rad_s))) == 0.0
    assert float(jnp.linalg.norm(change)) <= 1e-9 * float(jnp.linalg.norm(loads["head_torque_N_m"]))
    assert float(jnp.linalg.norm(momentum)) > 0.1
    # Multi-element engagement off: one element on the impact line, its axis along it.
    single = strain_gap3d.one_element(model, matrix, TEST, "liquid", data)
    g = model.geometry
    arm = np.asarray(single.liner.head_points_m[0] - g.strike_point_m)
    assert single.liner.num_elements == 1
    np.testing.assert_allclose(np.cross(arm, np.asarray(g.direction)), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(single.liner.normals[0]), -np.asarray(g.direction), atol=1e-12)
    assert float(np.dot(arm, np.asarray(g.direction))) > 0.0  # inside the shell, along the travel
    # Liner shear off.
    sheared = strain_gap3d.without_shear(model)
    assert float(jnp.max(sheared.liner.shear_stiffness_N_m)) == 0.0
    assert float(jnp.max(sheared.liner.shear_damping_N_s_m)) == 0.0
