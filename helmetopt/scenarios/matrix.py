"""The NFL linear-impactor test matrix: 8 locations x 3 speeds = 24 impacts.

:func:`load_test_matrix` reads ``helmetopt/data/nfl_test_matrix.toml`` (provenance of
every value is in that file) into a :class:`TestMatrix` whose arrays lead with the 24
tests, ordered location-major (A at 5.5, 7.4, 9.3 m/s, then AP, ...).
:func:`evaluate_matrix` runs all 24 impacts as one vmapped, jit-able, differentiable
call and scores each with the injury metrics.
"""

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._smooth import smooth_max
from .._validate import InputError
from ..constants import AP_SKULL_MASS_KG, BRAIN_MASS_KG, LR_SKULL_MASS_KG, STANDARD_GRAVITY_M_S2
from ..data_files import read_toml
from ..metrics.brain import DamageModel, brain_injury_criterion
from ..metrics.kinematics import head_injury_criteria, resultant
from ..metrics.strain import SMOOTH_SHARPNESS, KTHStrainNetwork
from ..models.head import THIM
from ..models.lossy_spring import LossySpring
from ..models.neck import HybridIIIHeadNeck, PlanarNeck
from ..models.pads.base import AbstractPad
from ..parallel import map_batch
from ..solvers import AbstractImpactSolver, ExponentialDIRKSolver
from .impactor import ImpactorRig, LinearImpactor
from .impactor_solve import ImpactTrajectory, simulate_impact
from .matrix_schema import check_matrix_tables


class TestMatrix(eqx.Module):
    """The 24 tests (leading axis) and the rig, shell and facemask shared by all of them.

    Per test: location index into ``location_names``, ram speed [m/s], the pad's stroke
    at that location [m], the impact line's eccentricity below the head CG [m], the
    facemask's share of the ram footprint [-], the ram's direction in the head's
    horizontal plane [rad] (0 = striking the front), the lateral share of THIM's skull
    mass and of the neck's bending [-] (sin^2 of that angle: 0 = A-P set, 1 = L-R
    set), the sign that turns the impactor's rotation into neck flexion (-1 for frontal
    impacts, which extend the neck, +1 for rear and side ones) and the unit rotation
    axis in the head frame. ``head_neck``: the Hybrid III head inertia, OC and neck.
    """

    __test__ = False  # a data class, not a pytest test case

    location_names: tuple[str, ...] = eqx.field(static=True)
    location_regions: tuple[str, ...] = eqx.field(static=True)
    location_index: Int[Array, " n"]
    speed_m_s: Float[Array, " n"]
    max_stroke_m: Float[Array, " n"]
    eccentricity_m: Float[Array, " n"]
    facemask_fraction: Float[Array, " n"]
    impact_azimuth_rad: Float[Array, " n"]
    lateral_share: Float[Array, " n"]
    flexion_sign: Float[Array, " n"]
    rotation_axis: Float[Array, "n 3"]
    engaged_area_m2: Float[Array, ""]
    rig: ImpactorRig
    shell: LossySpring
    facemask: LossySpring
    head_neck: HybridIIIHeadNeck

    @property
    def num_tests(self) -> int:
        return self.speed_m_s.shape[0]

    def test_labels(self) -> list[str]:
        """``"<location> @ <speed> m/s"`` for each test, in order."""
        speeds = np.asarray(self.speed_m_s)
        return [f"{self.location_names[i]} @ {v:g} m/s" for i, v in zip(np.asarray(self.location_index), speeds)]

    def impact_energy_J(self) -> np.ndarray:
        """Each test's ram kinetic energy at first contact [J]: the most the test can put
        into a pad (:mod:`helmetopt.scenarios.result_checks` bounds the stroke by it)."""
        return 0.5 * float(self.rig.ram_mass_kg) * np.asarray(self.speed_m_s) ** 2


DEFAULT_MATRIX_FILE = "nfl_test_matrix.toml"


def load_test_matrix(path: str | Path | None = None) -> TestMatrix:
    """Read a test-matrix TOML (default: the built-in NFL matrix) into a TestMatrix,
    after :func:`~helmetopt.scenarios.matrix_schema.check_matrix_tables`.

    The head-neck (inertia, OC, neck laws) is the built-in Hybrid III one,
    ``helmetopt/data/hybrid3_neck.toml``, whatever the matrix file."""
    data = read_toml(path, DEFAULT_MATRIX_FILE, "test-matrix file", "omit it to use the built-in NFL matrix")
    check_matrix_tables(data, f"built-in {DEFAULT_MATRIX_FILE}" if path is None else f"test-matrix file {str(path)!r}")
    try:
        return matrix_from_tables(data)
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(
            f"test-matrix file {str(path)!r} is malformed ({type(error).__name__}: {error}); "
            f"follow the layout of helmetopt/data/{DEFAULT_MATRIX_FILE}"
        ) from None


def matrix_from_tables(data: dict) -> TestMatrix:
    """The TestMatrix of a test-matrix file's parsed tables (the layout of
    ``helmetopt/data/nfl_test_matrix.toml``)."""
    locations = data["location"]
    speeds = [float(v) for v in data["speeds_m_s"]]
    scale = float(data["geometry"]["eccentricity_scale"])
    rows = [(i, loc, v) for i, loc in enumerate(locations) for v in speeds]

    def column(key):
        return jnp.asarray([float(loc[key]) for _, loc, _ in rows])

    axes = np.asarray([loc["rotation_axis"] for _, loc, _ in rows], dtype=float)
    azimuth = np.radians([float(loc["azimuth_deg"]) for _, loc, _ in rows])
    return TestMatrix(
        location_names=tuple(loc["name"] for loc in locations),
        location_regions=tuple(loc["region"] for loc in locations),
        location_index=jnp.asarray([i for i, _, _ in rows]),
        speed_m_s=jnp.asarray([v for _, _, v in rows]),
        max_stroke_m=column("max_stroke_m"),
        eccentricity_m=scale * column("base_eccentricity_m"),
        facemask_fraction=column("facemask_fraction"),
        impact_azimuth_rad=jnp.asarray(azimuth),
        lateral_share=jnp.asarray(np.sin(azimuth) ** 2),
        # Numerically zero cosines (side impacts) bend the neck laterally only.
        flexion_sign=jnp.asarray(np.where(np.cos(azimuth) > 1e-9, -1.0, 1.0)),
        rotation_axis=jnp.asarray(axes / np.linalg.norm(axes, axis=1, keepdims=True)),
        engaged_area_m2=jnp.asarray(float(data["pads"]["engaged_area_m2"])),
        rig=ImpactorRig(**{key: float(value) for key, value in data["rig"].items()}),
        shell=LossySpring(**data["shell"]),
        facemask=LossySpring(**data["facemask"]),
        head_neck=HybridIIIHeadNeck.from_toml(),
    )


MATRIX_TO_J211_SIGNS = (1.0, -1.0, -1.0)
"""The matrix's head frame (x forward, y left, z up) in SAE J211 axes (y right, z down)."""

MatrixSolver = AbstractImpactSolver
"""Any impact solver: the fixed-step batch path or the adaptive reference."""
BATCH_SOLVER = ExponentialDIRKSolver(step_s=5.0e-5, num_steps=600, save_every=2, first_stage_newton_iterations=1)
"""Default for matrix evaluation, design optimisation and sweeps: 30 ms in 50 us steps,
sampled at 10 kHz (the SAE J211 minimum for head acceleration), one Newton iteration in
the first stage and two in the second. Peak metrics are within 0.1 % of an rtol 1e-10
adaptive reference (``benchmarks/bench_accuracy.py``)."""
REPORTING_SOLVER = ExponentialDIRKSolver(step_s=1.25e-5, num_steps=2400, save_every=8)
"""For reported numbers (``helmetopt evaluate``): 12.5 us steps, 4x the work: the scheme
is second order, so the error falls ~16x (``benchmarks/bench_accuracy.py``)."""


MATRIX_CHUNK = 64
"""Impacts evaluated together per device (see :func:`helmetopt.parallel.map_batch`):
the fastest chunk in benchmarks/RESULTS.md's throughput runs; the 24-test matrix is one chunk."""


class MatrixMetrics(eqx.Module):
    """Injury metrics per test (leading axis n_tests; a scalar each for one test).

    Exact values for reporting; ``smooth_*`` differentiable stand-ins for objectives
    (upper log-mean-exp or p-norm aggregates, within ~1% of the exact values).
    ``mps95`` and ``csdm15``: the KTH-trained strain network's estimate of the brain's
    95th-percentile maximum principal strain and the share of elements over 0.15
    (:mod:`helmetopt.metrics.strain`), fed the record of :func:`head_rotation_j211`;
    ``strain_out_of_distribution`` flags a record whose features lie outside the
    network's training spread (``strain_max_abs_feature_z``, the largest |z-score|).
    """

    peak_linear_accel_g: Float[Array, "*n"]
    hic15: Float[Array, "*n"]
    peak_angular_accel_rad_s2: Float[Array, "*n"]
    peak_angular_velocity_rad_s: Float[Array, "*n"]
    bric: Float[Array, "*n"]
    damage: Float[Array, "*n"]
    max_relative_displacement_m: Float[Array, "*n"]
    smooth_hic15: Float[Array, "*n"]
    smooth_peak_angular_accel_rad_s2: Float[Array, "*n"]
    smooth_damage: Float[Array, "*n"]
    smooth_max_relative_displacement_m: Float[Array, "*n"]
    mps95: Float[Array, "*n"]
    csdm15: Float[Array, "*n"]
    smooth_mps95: Float[Array, "*n"]
    smooth_csdm15: Float[Array, "*n"]
    strain_max_abs_feature_z: Float[Array, "*n"]
    strain_out_of_distribution: Bool[Array, "*n"]
    peak_contact_force_N: Float[Array, "*n"]
    stroke_used_m: Float[Array, "*n"]
    bottomed_out: Bool[Array, "*n"]
    solver_succeeded: Bool[Array, "*n"]
    newton_residual: Float[Array, "*n"]


class HeadRotation(eqx.Module):
    """A test's head rotation in SAE J211 head axes (x forward, y right, z down), on the
    solver's sample times: the record the strain network and DAMAGE are fed."""

    time_s: Float[Array | np.ndarray, " t"]  # the fixed-step solver keeps its grid NumPy
    angular_velocity_rad_s: Float[Array, "t 3"]
    angular_accel_rad_s2: Float[Array, "t 3"]


def head_rotation_j211(trajectory: ImpactTrajectory, rotation_axis: Float[Array, " 3"]) -> HeadRotation:
    """The planar model's rotation about ``rotation_axis`` (unit, in the matrix's head
    frame: x forward, y left, z up) as 3-D vectors in J211 axes."""
    axis_j211 = rotation_axis * jnp.asarray(MATRIX_TO_J211_SIGNS)
    return HeadRotation(
        time_s=trajectory.time_s,
        angular_velocity_rad_s=trajectory.angular_velocity_rad_s[:, None] * axis_j211,
        angular_accel_rad_s2=trajectory.angular_accel_rad_s2[:, None] * axis_j211,
    )


class HeadKinematics(eqx.Module):
    """A test's head-CG kinematics in SAE J211 head axes (x forward, y right, z down) on
    the solver's sample times: linear acceleration [g] along the impact line (the
    planar model has no other), angular velocity [rad/s] and acceleration [rad/s^2]
    about the location's rotation axis (:func:`head_rotation_j211`, the strain
    network's record). Leading axes batch the tests."""

    time_s: Float[Array | np.ndarray, "*n t"]  # the fixed-step solver keeps its grid NumPy
    linear_accel_g: Float[Array, "*n t 3"]
    angular_velocity_rad_s: Float[Array, "*n t 3"]
    angular_accel_rad_s2: Float[Array, "*n t 3"]


def head_kinematics_j211(trajectory: ImpactTrajectory, matrix: TestMatrix, index) -> HeadKinematics:
    """Test ``index``'s kinematics: the acceleration along the impact line, signed
    towards the ram (its direction ``(cos a, sin a, 0)`` in the matrix's head frame for
    the ram's azimuth ``a``), and the rotation of :func:`head_rotation_j211`."""
    azimuth = matrix.impact_azimuth_rad[index]
    towards_ram = jnp.stack([jnp.cos(azimuth), jnp.sin(azimuth), 0.0]) * jnp.asarray(MATRIX_TO_J211_SIGNS)
    rotation = head_rotation_j211(trajectory, matrix.rotation_axis[index])
    return HeadKinematics(
        time_s=rotation.time_s,
        linear_accel_g=trajectory.head_accel_m_s2[:, None] * towards_ram / STANDARD_GRAVITY_M_S2,
        angular_velocity_rad_s=rotation.angular_velocity_rad_s,
        angular_accel_rad_s2=rotation.angular_accel_rad_s2,
    )


def matrix_kinematics(matrix: TestMatrix, pads: AbstractPad, solver: MatrixSolver = BATCH_SOLVER) -> HeadKinematics:
    """Every test's :class:`HeadKinematics` (leading axis n_tests), ``pads`` batched as
    for :func:`evaluate_matrix`."""

    def one(index, pad):
        _, trajectory = _simulated_test(matrix, index, pad, solver)
        return head_kinematics_j211(trajectory, matrix, index)

    return _map_tests(matrix, pads, one)


def evaluate_matrix_records(
    matrix: TestMatrix, pads: AbstractPad, solver: MatrixSolver = BATCH_SOLVER
) -> tuple[MatrixMetrics, HeadKinematics]:
    """:func:`evaluate_matrix`'s metrics and :func:`matrix_kinematics`' records of every
    test from one simulation of each (the records the metrics scored)."""

    def one(index, pad):
        impactor, trajectory = _simulated_test(matrix, index, pad, solver)
        metrics = score_impact(trajectory, matrix.rotation_axis[index], impactor)
        return metrics, head_kinematics_j211(trajectory, matrix, index)

    return _map_tests(matrix, pads, one)


def score_impact(
    trajectory: ImpactTrajectory, rotation_axis: Float[Array, " 3"], impactor: LinearImpactor
) -> MatrixMetrics:
    """Metrics of one impact. Linear acceleration is the head-CG acceleration along the
    impact line (the resultant, as the model is planar); rotation is about
    ``rotation_axis`` (unit, in the matrix's head frame: x forward, y left, z up) for
    BrIC and DAMAGE, which take SAE J211 axes (x forward, y right, z down).
    ``bottomed_out`` is ``impactor``'s rule (:meth:`LinearImpactor.bottomed_out`)."""
    time = trajectory.time_s
    accel_g = jnp.abs(trajectory.head_accel_m_s2) / STANDARD_GRAVITY_M_S2
    alpha = trajectory.angular_accel_rad_s2
    rotation = head_rotation_j211(trajectory, rotation_axis)
    damage_model = DamageModel()
    step = time[1] - time[0]
    damage_displacement = resultant(damage_model.displacement(step, rotation.angular_accel_rad_s2))
    network = KTHStrainNetwork.shipped()
    record = (rotation.time_s, rotation.angular_velocity_rad_s, rotation.angular_accel_rad_s2)
    strain, smooth_strain = network.exact_and_smooth(*record, sharpness=SMOOTH_SHARPNESS)
    relative = jnp.abs(trajectory.relative_displacement_m)
    beta = damage_model.displacement_to_damage
    stroke_used = jnp.max(trajectory.stroke_m)
    hic, smooth_hic = head_injury_criteria(time, accel_g, 0.015)
    return MatrixMetrics(
        peak_linear_accel_g=jnp.max(accel_g),
        hic15=hic,
        peak_angular_accel_rad_s2=jnp.max(jnp.abs(alpha)),
        peak_angular_velocity_rad_s=jnp.max(jnp.abs(trajectory.angular_velocity_rad_s)),
        bric=brain_injury_criterion(rotation.angular_velocity_rad_s),
        damage=beta * jnp.max(damage_displacement),
        max_relative_displacement_m=jnp.max(relative),
        smooth_hic15=smooth_hic,
        smooth_peak_angular_accel_rad_s2=smooth_max(jnp.abs(alpha)),
        smooth_damage=beta * smooth_max(damage_displacement),
        smooth_max_relative_displacement_m=smooth_max(relative),
        mps95=strain.mps95,
        csdm15=strain.csdm15,
        smooth_mps95=smooth_strain.mps95,
        smooth_csdm15=smooth_strain.csdm15,
        strain_max_abs_feature_z=strain.max_abs_feature_z,
        strain_out_of_distribution=strain.out_of_distribution,
        peak_contact_force_N=jnp.max(trajectory.contact_force_N),
        stroke_used_m=stroke_used,
        bottomed_out=impactor.bottomed_out(stroke_used),
        solver_succeeded=trajectory.solver_succeeded,
        newton_residual=trajectory.newton_residual,
    )


def impactor_for_test(matrix: TestMatrix, index, pad: AbstractPad) -> LinearImpactor:
    """The impact model of test ``index`` with this (unbatched) pad."""
    lateral = matrix.lateral_share[index]
    skull = (1.0 - lateral) * AP_SKULL_MASS_KG + lateral * LR_SKULL_MASS_KG
    return LinearImpactor(
        rig=matrix.rig,
        head=THIM(skull, BRAIN_MASS_KG),
        neck=PlanarNeck(matrix.head_neck, lateral, matrix.flexion_sign[index]),
        pad=pad,
        shell=matrix.shell,
        facemask=matrix.facemask,
        eccentricity_m=matrix.eccentricity_m[index],
        facemask_fraction=matrix.facemask_fraction[index],
    )


def evaluate_test(matrix: TestMatrix, index, pad: AbstractPad, solver: MatrixSolver = BATCH_SOLVER) -> MatrixMetrics:
    """Simulate and score test ``index`` with one (unbatched) pad."""
    impactor, trajectory = _simulated_test(matrix, index, pad, solver)
    return score_impact(trajectory, matrix.rotation_axis[index], impactor)


def _simulated_test(matrix: TestMatrix, index, pad: AbstractPad, solver: MatrixSolver):
    """Test ``index``'s impactor with ``pad`` and its simulated trajectory."""
    impactor = impactor_for_test(matrix, index, pad)
    return impactor, simulate_impact(impactor, matrix.speed_m_s[index], solver)


def _require_batched(matrix: TestMatrix, pads: AbstractPad) -> None:
    for leaf in jax.tree.leaves(eqx.filter(pads, eqx.is_array)):
        if leaf.ndim == 0 or leaf.shape[0] != matrix.num_tests:
            raise InputError(
                f"pads must carry one pad per test (leading axis {matrix.num_tests}); got a leaf of "
                f"shape {tuple(leaf.shape)}: build them with helmet_pads or jax.vmap"
            )


def evaluate_matrix(matrix: TestMatrix, pads: AbstractPad, solver: MatrixSolver = BATCH_SOLVER) -> MatrixMetrics:
    """All tests in one batched call; ``pads`` has a leading axis of n_tests on every
    array leaf (test i uses pad i). Jit-able and differentiable in the pads' leaves;
    chunked, and split over all devices when there are several."""
    return _map_tests(matrix, pads, lambda index, pad: evaluate_test(matrix, index, pad, solver))


def _map_tests(matrix: TestMatrix, pads: AbstractPad, per_test):
    """``per_test(index, pad)`` of every test of ``matrix``, test i with pad i of the
    batched ``pads``: chunked, and split over all devices when there are several
    (:func:`~helmetopt.parallel.map_batch`)."""
    _require_batched(matrix, pads)
    pad_arrays, pad_static = eqx.partition(pads, eqx.is_array)

    def one(inputs):
        index, pad_leaves = inputs
        return per_test(index, eqx.combine(pad_leaves, pad_static))

    return map_batch(one, (jnp.arange(matrix.num_tests), pad_arrays), MATRIX_CHUNK)


def pad_for_test(pads: AbstractPad, index: int) -> AbstractPad:
    """Pad ``index`` of a batched pad pytree."""
    return jax.tree.map(lambda leaf: leaf[index] if eqx.is_array(leaf) else leaf, pads)


__all__ = [
    "HeadKinematics",
    "HeadRotation",
    "MatrixMetrics",
    "TestMatrix",
    "evaluate_matrix",
    "evaluate_matrix_records",
    "evaluate_test",
    "head_kinematics_j211",
    "head_rotation_j211",
    "matrix_kinematics",
    "impactor_for_test",
    "load_test_matrix",
    "pad_for_test",
    "score_impact",
]
