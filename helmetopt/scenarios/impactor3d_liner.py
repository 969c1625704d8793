"""The NFL tests on the 3-D model with a given liner (docs/model.md section 16.9): the
liner of a liner design (:class:`~helmetopt.optimize.liner_design.LinerDesign`), its
dampers at their own positions, in place of the data file's layout."""

import equinox as eqx
import jax
import jax.numpy as jnp

from ..models.liner import LinerElements
from .impactor3d import Impactor3D
from .impactor3d_build import impactor3d_for_test, load_impactor3d_data
from .matrix import TestMatrix


def liner_shear(data: dict | None = None) -> tuple[float, float]:
    """The liner's shear law ``(k_t [N/m], c_t [N s/m])`` per element, from the 3-D
    impactor's data (ASSUMED there, with priors)."""
    liner = (load_impactor3d_data() if data is None else data)["liner"]
    return float(liner["shear_stiffness_N_m"]), float(liner["shear_damping_N_s_m"])


def impactors3d_for_liner(
    matrix: TestMatrix, liner: LinerElements, helmet: str = "liquid", data: dict | None = None
) -> Impactor3D:
    """Every test of ``matrix`` as one batched :class:`Impactor3D` (array leaves lead
    with the test) with ``liner`` between head and shell, whatever its number of
    elements, and ``helmet``'s shell body (mass from the paper's table); the rest of
    each test as :func:`~helmetopt.scenarios.impactor3d_build.impactor3d_for_test`
    builds it. The geometry is NumPy: build outside a trace (``liner`` may be traced)."""
    data = load_impactor3d_data() if data is None else data
    models = [
        eqx.tree_at(lambda m: m.liner, impactor3d_for_test(matrix, i, helmet, data, liner.pads), liner)
        for i in range(matrix.num_tests)
    ]
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *models)
