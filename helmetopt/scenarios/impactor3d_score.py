"""The 3-D impactor's outputs in SAE J211 head axes and their metrics (docs/model.md section 16).

J211 head axes: x forward, y right, z down; the model's head axes are x forward, y
left, z up (:data:`~helmetopt.scenarios.matrix.MATRIX_TO_J211_SIGNS`). The record is
the head CG's linear acceleration and the head's angular velocity and acceleration, all
three axes, as a Hybrid III's nine-accelerometer array reports them, fed to the same
metrics as the planar matrix: HIC15 on the resultant, BrIC and DAMAGE on the three
axes, MPS95 and CSDM15 from the KTH-trained network.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._programs import stored_jit
from .._smooth import smooth_max
from ..constants import STANDARD_GRAVITY_M_S2
from ..constants import TRAINING_SOLVERS_3D as TRAINING_SOLVER_NAMES_3D
from ..metrics.brain import DamageModel, brain_injury_criterion
from ..metrics.kinematics import head_injury_criteria, resultant
from ..metrics.strain import SMOOTH_SHARPNESS, KTHStrainNetwork
from ..models.pads.base import pad_bottomed_out
from ..solvers import AbstractImpactSolver, FixedStepRK4Solver, Tsit5Solver
from ..solvers.adaptive import FULL_CHECKPOINT_MAX_STEPS
from .impactor3d import Impactor3D
from .matrix import MATRIX_TO_J211_SIGNS, HeadKinematics, MatrixMetrics

SOLVER_3D = Tsit5Solver(duration_s=0.03, num_samples=301, rtol=1e-6, atol=1e-9)
"""30 ms sampled at 10 kHz (the J211 minimum for head acceleration); rtol 1e-6 holds the
energy balance to ~1e-8 relative in the NFL tests."""
FIXED_STEP_SOLVER_3D = FixedStepRK4Solver(duration_s=0.03, num_samples=301, steps_per_sample=16)
"""The same samples by classical RK4 at 6.25 us steps, the longest step whose worst peak
error on the 24 tests (peak linear and angular acceleration, angular velocity, HIC15,
DAMAGE, MPS95 against Tsit5 at rtol 1e-10) is within :data:`SOLVER_3D`'s (convergence
study: benchmarks/RESULTS.md, 3-D impactor). A fixed trip count: no lane of a vmapped
batch waits on another, and reverse mode is a checkpointed scan."""
TRAINING_SOLVERS_3D = {
    "rk4": FIXED_STEP_SOLVER_3D,
    "tsit5": Tsit5Solver(duration_s=0.03, num_samples=301, rtol=1e-8, atol=1e-11, max_steps=FULL_CHECKPOINT_MAX_STEPS),
}
"""The solvers the optimiser may differentiate the 3-D model with (``[scenario] solver_3d``;
names: :data:`~helmetopt.constants.TRAINING_SOLVERS_3D`). Not :data:`SOLVER_3D`: the
derivative of an adaptive solve holds the steps its controller chose for the state fixed,
and through the liner's end stop those steps do not resolve the state's sensitivity
(forward and reverse mode alike), so its gradient is biased unless rtol is near 1e-8
(``"tsit5"``: the faster step once compiled; its step limit, several times the steps the
24 tests take, lets reverse mode keep every step rather than recompute between
checkpoints, which compiles and runs faster: benchmarks/RESULTS.md). ``"rk4"``, the default, is right by
construction: its gradient is the exact derivative of a map as accurate as
:data:`SOLVER_3D` (docs/model.md section 16.8)."""
TRAINING_SOLVER_3D = TRAINING_SOLVERS_3D[TRAINING_SOLVER_NAMES_3D[0]]
"""The default of :data:`TRAINING_SOLVERS_3D` (``Matrix3DModel.training_solver``)."""


def simulate_impact3d(
    model: Impactor3D, speed_m_s: ArrayLike, solver: AbstractImpactSolver = SOLVER_3D
) -> tuple[HeadKinematics, dict]:
    """The impact's head kinematics in J211 axes, and the peak of each liner element's
    stroke [m] and normal force [N] and the ram cap's force [N]."""
    signs = jnp.asarray(MATRIX_TO_J211_SIGNS)

    def observe(y, rate, forces):
        accel, omega, alpha = model.head_kinematics_from_rate(y, rate)
        return {
            "linear_accel_g": signs * accel / STANDARD_GRAVITY_M_S2,
            "angular_velocity_rad_s": signs * omega,
            "angular_accel_rad_s2": signs * alpha,
            "element_stroke_m": model.contact_strokes_m(y)[2:],
            "element_force_N": forces[2:],
            "ram_cap_force_N": forces[0],
            # resultant: its gradient is 0, not NaN, at the zero offset of first contact
            "relative_displacement_m": resultant(y.brain.position_m - y.skull.position_m),
        }

    solution = solver.solve_with_rates(model, model.initial_state(speed_m_s), observe)
    s = solution.samples
    kinematics = HeadKinematics(
        time_s=solver.sample_times_s(),
        linear_accel_g=s["linear_accel_g"],
        angular_velocity_rad_s=s["angular_velocity_rad_s"],
        angular_accel_rad_s2=s["angular_accel_rad_s2"],
    )
    keys = ("element_stroke_m", "element_force_N", "ram_cap_force_N", "relative_displacement_m")
    peaks = {key: jnp.max(s[key], axis=0) for key in keys}
    peaks["smooth_relative_displacement_m"] = smooth_max(s["relative_displacement_m"])
    peaks["succeeded"] = solution.succeeded
    peaks["newton_residual"] = solution.newton_residual
    return kinematics, peaks


NOISE_FLOOR = 1e-6
"""A rotation channel whose peak is below this share of the record's largest channel is
numerical zero (the off-plane axes of a symmetric impact carry ~1e-12 rad/s of round-off):
set to 0 before the strain network, whose features count each channel's local extrema,
so that round-off cannot add peaks (without it a symmetric test's MPS95 moved by up to
half with the batch it was solved in)."""


def _without_round_off(channels: Float[Array, "t 3"]) -> Float[Array, "t 3"]:
    peaks = jnp.max(jnp.abs(channels), axis=0)
    return channels * jax.lax.stop_gradient(peaks > NOISE_FLOOR * jnp.max(peaks))


def score_kinematics3d(kinematics: HeadKinematics) -> dict[str, Float[Array, ""]]:
    """HIC15, peak resultant linear acceleration [g], peak resultant angular velocity
    [rad/s] and acceleration [rad/s^2], BrIC, DAMAGE, MPS95 and CSDM15 of one record
    (rotation channels below :data:`NOISE_FLOOR` set to zero first), the strain
    network's extrapolation flag, and the ``smooth_*`` stand-ins of the planar
    :class:`~helmetopt.scenarios.matrix.MatrixMetrics` (the same aggregates, on the
    resultants)."""
    kinematics = HeadKinematics(
        time_s=kinematics.time_s,
        linear_accel_g=kinematics.linear_accel_g,
        angular_velocity_rad_s=_without_round_off(kinematics.angular_velocity_rad_s),
        angular_accel_rad_s2=_without_round_off(kinematics.angular_accel_rad_s2),
    )
    time = kinematics.time_s
    accel = resultant(kinematics.linear_accel_g)
    alpha = resultant(kinematics.angular_accel_rad_s2)
    hic, smooth_hic = head_injury_criteria(time, accel, 0.015)
    damage_model = DamageModel()
    step = time[1] - time[0]
    displacement = resultant(damage_model.displacement(step, kinematics.angular_accel_rad_s2))
    strain, smooth_strain = KTHStrainNetwork.shipped().exact_and_smooth(
        time, kinematics.angular_velocity_rad_s, kinematics.angular_accel_rad_s2, sharpness=SMOOTH_SHARPNESS
    )
    beta = damage_model.displacement_to_damage
    return {
        "hic15": hic,
        "peak_linear_accel_g": jnp.max(accel),
        "peak_angular_velocity_rad_s": jnp.max(resultant(kinematics.angular_velocity_rad_s)),
        "peak_angular_accel_rad_s2": jnp.max(alpha),
        "bric": brain_injury_criterion(kinematics.angular_velocity_rad_s),
        "damage": beta * jnp.max(displacement),
        "mps95": strain.mps95,
        "csdm15": strain.csdm15,
        "smooth_hic15": smooth_hic,
        "smooth_peak_angular_accel_rad_s2": smooth_max(alpha),
        "smooth_damage": beta * smooth_max(displacement),
        "smooth_mps95": smooth_strain.mps95,
        "smooth_csdm15": smooth_strain.csdm15,
        "strain_max_abs_feature_z": strain.max_abs_feature_z,
        "strain_out_of_distribution": strain.out_of_distribution,
    }


def score_impact3d(
    model: Impactor3D, speed_m_s: ArrayLike, solver: AbstractImpactSolver = SOLVER_3D
) -> tuple[MatrixMetrics, HeadKinematics]:
    """One 3-D impact scored as the planar model scores one
    (:func:`~helmetopt.scenarios.matrix.score_impact`): the same
    :class:`~helmetopt.scenarios.matrix.MatrixMetrics`, the contract both impactor
    models meet (:mod:`helmetopt.scenarios.impact_models`). Linear acceleration is the
    resultant, rotation the three J211 axes; ``max_relative_displacement_m`` is THIM's
    brain-skull offset's length; ``stroke_used_m`` the largest liner element's stroke
    and ``bottomed_out`` whether any element went past its pad's stroke by more than
    the end stop's onset width (the planar rule, element by element);
    ``peak_contact_force_N`` the ram cap's peak force. Also returns the scored record
    (J211 head axes), which ``evaluate --kinematics`` exports."""
    metrics, kinematics, _ = score_impact3d_elements(model, speed_m_s, solver)
    return metrics, kinematics


def score_impact3d_elements(
    model: Impactor3D, speed_m_s: ArrayLike, solver: AbstractImpactSolver = SOLVER_3D
) -> tuple[MatrixMetrics, HeadKinematics, Float[Array, " e"]]:
    """:func:`score_impact3d` and each liner element's peak stroke [m] (the stroke a
    liner design's dampers use: ``evaluate --design LINER.json --plot``)."""
    kinematics, peaks = simulate_impact3d(model, speed_m_s, solver)
    scores = score_kinematics3d(kinematics)
    onset = model.liner.bottoming.onset_width_m
    metrics = MatrixMetrics(
        **scores,
        max_relative_displacement_m=peaks["relative_displacement_m"],
        smooth_max_relative_displacement_m=peaks["smooth_relative_displacement_m"],
        peak_contact_force_N=peaks["ram_cap_force_N"],
        stroke_used_m=jnp.max(peaks["element_stroke_m"]),
        bottomed_out=jnp.any(pad_bottomed_out(peaks["element_stroke_m"], model.liner.pads.max_stroke_m, onset)),
        solver_succeeded=peaks["succeeded"],
        newton_residual=peaks["newton_residual"],
    )
    return metrics, kinematics, peaks["element_stroke_m"]


def score_impacts3d(
    models: Impactor3D, speeds_m_s: Float[Array, " n"], solver=SOLVER_3D
) -> tuple[MatrixMetrics, HeadKinematics]:
    """:func:`score_impact3d` over a batch (``models``' array leaves lead with the batch)."""
    return jax.vmap(lambda model, speed: score_impact3d(model, speed, solver))(models, speeds_m_s)


def score_impacts3d_elements(
    models: Impactor3D, speeds_m_s: Float[Array, " n"], solver=SOLVER_3D
) -> tuple[MatrixMetrics, HeadKinematics, Float[Array, "n e"]]:
    """:func:`score_impact3d_elements` over a batch (``models``' array leaves lead with the batch)."""
    return jax.vmap(lambda model, speed: score_impact3d_elements(model, speed, solver))(models, speeds_m_s)


def _fields(module) -> dict:
    return {field.name: getattr(module, field.name) for field in dataclasses.fields(module)}


def _scored_fields3d(models: Impactor3D, speeds_m_s: Float[Array, " n"], solver: AbstractImpactSolver) -> dict:
    metrics, kinematics, strokes = score_impacts3d_elements(models, speeds_m_s, solver)
    return _fields(metrics) | {"kinematics": _fields(kinematics), "element_stroke_m": strokes}


_scored_program3d = stored_jit("evaluate-3d", _scored_fields3d)


def scored_fields3d(models: Impactor3D, speeds_m_s: ArrayLike, solver: AbstractImpactSolver = SOLVER_3D) -> dict:
    """:func:`score_impacts3d_elements` of a batch (``models``' array leaves lead with
    the batch) as plain containers: every :class:`MatrixMetrics` field by name, under
    ``kinematics`` the scored J211 records' fields and under ``element_stroke_m``
    [batch, elements] each liner element's peak stroke [m]. One compiled program
    (:func:`~helmetopt._programs.stored_jit`) for every batch of a size, structure and
    solver: ``helmetopt evaluate --model 3d`` (its tests, its export and liner plot)
    and a 3-D sweep's chunks (:func:`~helmetopt.scenarios.sweep3d.sweep_metrics3d_for`)
    run the same one. Eager only: the leaves go to the host first, so that weakly and
    strongly typed leaves of equal values give one program."""
    on_host = jax.tree.map(lambda leaf: np.asarray(leaf) if eqx.is_array(leaf) else leaf, models)
    return _scored_program3d(on_host, np.asarray(speeds_m_s, dtype=float), solver)


def evaluate_impacts3d(models: Impactor3D, speeds_m_s: Float[Array, " n"], solver=SOLVER_3D) -> dict:
    """Metrics of a batch of impacts (``models``' array leaves lead with the batch)."""

    def one(model, speed):
        kinematics, peaks = simulate_impact3d(model, speed, solver)
        return score_kinematics3d(kinematics) | peaks

    return jax.vmap(one)(models, speeds_m_s)
