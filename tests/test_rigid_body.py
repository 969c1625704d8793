"""Rigid-body algebra (docs/model.md section 16): the closed-form 3 x 3 solve that
Euler's equations use, against LU."""

import jax
import numpy as np

from helmetopt.models.rigid_body import solve_3x3
from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data
from helmetopt.scenarios.matrix import load_test_matrix


def _spd(rng, condition):
    """A random symmetric positive definite 3 x 3 matrix of this condition number."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag([1.0, np.sqrt(condition), condition]) @ q.T


def test_closed_form_solve_matches_lu_on_the_model_s_inertias_and_random_matrices():
    model = impactor3d_for_test(load_test_matrix(), 0, "liquid", load_impactor3d_data())
    rng = np.random.default_rng(0)
    inertias = [model.head_inertia_kg_m2, model.shell.inertia_kg_m2, model.carriage.inertia_kg_m2]
    # Up to condition 1e3, 100x beyond a body's tensor.
    inertias += [_spd(rng, c) * 10.0 ** rng.uniform(-4, 0) for c in (1.0, 3.0, 10.0, 100.0, 1000.0)]
    # and non-symmetric ones, where a row for a column would show
    inertias += [rng.normal(size=(3, 3)) + 3.0 * np.eye(3) for _ in range(3)]
    solve = jax.jit(jax.vmap(solve_3x3, in_axes=(None, 0)))
    for inertia in inertias:
        rhs = rng.normal(size=(16, 3))
        expected = np.linalg.solve(np.asarray(inertia), rhs.T).T
        got = np.asarray(solve(inertia, rhs))
        scale = np.max(np.abs(expected))
        # cond * eps <= 2.2e-13 of the solution's scale for cond <= 1e3; 1e-12 leaves
        # a factor 4.5 for the formula's few roundings
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)
