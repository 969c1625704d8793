"""The 3-D impactor (docs/model.md section 16): conservation, the planar reduction,
gradients, and the rigid-body dynamics against MuJoCo.

Compiles are shared: one jitted program (a solve of the 25-element model and its
forward-mode derivative along one parameter direction) serves free flight, the rig, the
planar reduction (its liner widened to 25 elements that carry nothing) and the gradient
check; the scorers are compiled, not run op by op.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helmetopt.models.neck import HybridIIIHeadNeck, NeckBendingLaw, SagittalNeck
from helmetopt.models.neck3d import OccipitalJoint
from helmetopt.models.rigid_body import (
    RigidBody,
    RigidBodyState,
    RotationState,
    TranslationState,
    point_position_m,
    point_velocity_m_s,
    rotation_matrix,
)
from helmetopt.scenarios.helmets import helmet_pads
from helmetopt.scenarios.impactor3d_build import impactor3d_for_test, load_impactor3d_data, planar_reduction
from helmetopt.scenarios.impactor3d_score import FIXED_STEP_SOLVER_3D
from helmetopt.scenarios.impactor_solve import simulate_impact
from helmetopt.scenarios.matrix import HeadKinematics, impactor_for_test, load_test_matrix, pad_for_test
from helmetopt.solvers import FixedStepRK4Solver, Tsit5Solver

TIGHT = Tsit5Solver(duration_s=0.012, num_samples=61, rtol=1e-8, atol=1e-11, max_steps=60000)
"""rtol 1e-8 holds energy and momentum to ~1e-8 relative here, 100x inside the checks."""


def _observe(model):
    def observe(y, forces):
        accel, omega, alpha = model.head_kinematics_head_axes(y)
        return {
            "energy_J": model.energy_balance_J(y),
            "momentum": model.momentum_kg_m_s(y),
            "angular_momentum": model.angular_momentum_kg_m2_s(y),
            "accel": accel,
            "omega": omega,
            "alpha": alpha,
            "delta": jnp.linalg.norm(y.brain.position_m - y.skull.position_m),
            "dissipated_J": y.neck_dissipated_J + y.brain_dissipated_J,
        }

    return observe


def _samples(model, y0):
    """The observed samples of one solve (forward-mode adjoint, so that ``jax.jvp`` goes
    through it)."""
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(model.vector_field),
        diffrax.Tsit5(),
        0.0,
        TIGHT.duration_s,
        TIGHT.initial_step_s,
        y0,
        stepsize_controller=diffrax.PIDController(rtol=TIGHT.rtol, atol=TIGHT.atol),
        saveat=diffrax.SaveAt(ts=TIGHT.sample_times_s()),
        max_steps=TIGHT.max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    observe = _observe(model)

    def observed(y):
        # Only the gradient check's two quantities carry tangents: the other
        # observations (each a pass through the model's loads) would double the compile.
        samples = jax.lax.stop_gradient(observe(y, None))
        return samples | {
            "omega_tangent": y.head_rotation.angular_velocity_rad_s,
            "delta_tangent": jnp.linalg.norm(y.brain.position_m - y.skull.position_m),
        }

    samples = jax.vmap(observed)(solution.ys)
    return samples | {"succeeded": solution.result == diffrax.RESULTS.successful}


@eqx.filter_jit
def _solve_with_tangent(model, y0, tangent):
    """The one compiled program of this file's 3-D checks: the samples of a solve and
    their derivative along ``tangent`` (a direction in the model's parameters, a
    pytree of ``model``'s float leaves; zeros where only the forward is wanted). Free
    flight, the rig, the planar reduction and the gradient share it (same pytree
    layout: the reduction's liner is widened to 25 elements)."""
    parameters, static = eqx.partition(model, eqx.is_inexact_array)
    return jax.jvp(lambda p: _samples(eqx.combine(p, static), y0), (parameters,), (tangent,))


def _no_tangent(model):
    return jax.tree.map(jnp.zeros_like, eqx.filter(model, eqx.is_inexact_array))


def _solve(model, y0):
    """The forward samples (the shared program with a zero tangent)."""
    samples, _ = _solve_with_tangent(model, y0, _no_tangent(model))
    return samples


@pytest.fixture(scope="module")
def matrix():
    return load_test_matrix()


@pytest.fixture(scope="module")
def oblique(matrix):
    """Location D (rear oblique, shell) at 9.3 m/s with the foam liner: the 25-element model."""
    index = matrix.location_names.index("D") * 3 + 2
    return impactor3d_for_test(matrix, index, "foam", load_impactor3d_data()), matrix.speed_m_s[index]


def _relative_drift(history, scale):
    history = np.asarray(history)
    return np.max(np.abs(history - history[0])) / scale


@pytest.mark.slow
def test_free_flight_conserves_momentum_angular_momentum_and_energy(oblique):
    """No rail, no ram: the carriage free in every direction, the ram 1 m clear; the head
    spinning and the shell thrown onto it, so the liner, THIM and the neck all act. Only
    internal forces: linear and angular momentum about the world origin are constant,
    and mechanical energy plus the laws' work and dissipation is constant."""
    model, _ = oblique
    model = eqx.tree_at(
        lambda m: (m.carriage_free_translation, m.carriage_free_rotation), model, (jnp.ones(3), jnp.ones(()))
    )
    y0 = model.initial_state(jnp.zeros(()), ram_gap_m=1.0)  # strong-typed arrays as in the rig test: one compile
    y0 = eqx.tree_at(
        lambda y: (y.head_rotation.angular_velocity_rad_s, y.shell.translation.velocity_m_s, y.carriage),
        y0,
        (
            jnp.asarray([12.0, -20.0, 30.0]),
            jnp.asarray([3.0, -1.5, 1.0]),
            RigidBodyState(
                TranslationState(y0.carriage.translation.position_m, jnp.asarray([0.4, 0.2, -0.3])),
                RotationState(y0.carriage.rotation.orientation, jnp.asarray([1.0, -2.0, 0.5])),
            ),
        ),
    )
    s = _solve(model, y0)
    assert bool(s["succeeded"])
    assert np.max(np.asarray(s["dissipated_J"])) > 1e-3 * float(s["energy_J"][0])  # the laws did act
    momentum_scale = np.linalg.norm(np.asarray(s["momentum"][0]))
    assert _relative_drift(s["momentum"], momentum_scale) <= 1e-6
    angular_scale = np.linalg.norm(np.asarray(s["angular_momentum"][0]))
    assert _relative_drift(s["angular_momentum"], angular_scale) <= 1e-6
    assert _relative_drift(s["energy_J"], float(s["energy_J"][0])) <= 1e-6


@pytest.mark.slow
def test_rig_conserves_momentum_along_the_rail_and_closes_the_energy_balance(oblique):
    """The NFL test D at 9.3 m/s: the rails of ram and carriage take loads across the
    impact line only, so momentum along it is the ram's initial one, and the energy
    balance closes; the oblique strike turns the head about more than one axis."""
    model, speed = oblique
    s = _solve(model, model.initial_state(speed))
    assert bool(s["succeeded"])
    initial_momentum = float(model.ram_mass_kg * speed)
    assert _relative_drift(np.asarray(s["momentum"])[:, 0], initial_momentum) <= 1e-6
    assert _relative_drift(s["energy_J"], float(s["energy_J"][0])) <= 1e-6
    omega = np.abs(np.asarray(s["omega"])).max(axis=0)
    assert np.sort(omega)[-2] > 0.1 * omega.max()


def _with_inert_elements(model, count):
    """``model``'s one-element liner widened to ``count`` elements by copies that carry
    exactly nothing (no area, an end stop 1 m away, no shear): the same physics in the
    pytree layout of the 25-element model, so the reduction shares its compiled solve."""
    liner = model.liner

    def widen(leaf):
        return jnp.concatenate([leaf, jnp.repeat(leaf, count - 1, axis=0)])

    pads = jax.tree.map(widen, liner.pads)
    pads = eqx.tree_at(
        lambda p: (p.area_m2, p.max_stroke_m), pads, (pads.area_m2.at[1:].set(0.0), pads.max_stroke_m.at[1:].set(1.0))
    )
    return eqx.tree_at(
        lambda m: (m.liner.head_points_m, m.liner.normals, m.liner.pads),
        model,
        (widen(liner.head_points_m), widen(liner.normals), pads),
    )


@pytest.fixture(scope="module")
def reduction(matrix):
    index = matrix.location_names.index("F") * 3  # front, in the mid-sagittal plane, 5.5 m/s
    pad = pad_for_test(helmet_pads("foam", matrix), index)
    return matrix, index, pad, planar_reduction(matrix, index, pad)


@pytest.mark.slow
def test_reduces_to_the_planar_model(reduction):
    """Shell bonded to the line (its CG, the ram contact and a single liner element on
    the impact line, no shear), a frontal impact: the first 12 ms (rotations below
    0.05 rad, where the planar model's small-angle levers hold) give the planar
    model's peaks within 1 %. (Over 30 ms at 9.3 m/s the head turns by ~0.7 rad and
    the 3-D model's peak rotation speed falls 7-15 % below the planar one's:
    docs/model.md section 16.)"""
    matrix, index, pad, model = reduction
    speed = matrix.speed_m_s[index]
    planar = simulate_impact(impactor_for_test(matrix, index, pad), speed, TIGHT)
    model = _with_inert_elements(model, 25)
    s = _solve(model, model.initial_state(speed))
    assert bool(s["succeeded"])
    pairs = {
        "linear acceleration": (planar.head_accel_m_s2, np.linalg.norm(np.asarray(s["accel"]), axis=1)),
        "angular velocity": (planar.angular_velocity_rad_s, np.asarray(s["omega"])[:, 1]),
        "angular acceleration": (planar.angular_accel_rad_s2, np.asarray(s["alpha"])[:, 1]),
        "brain-skull displacement": (planar.relative_displacement_m, s["delta"]),
    }
    for name, (flat, spatial) in pairs.items():
        peak_planar, peak_3d = np.max(np.abs(np.asarray(flat))), np.max(np.abs(np.asarray(spatial)))
        assert abs(peak_3d / peak_planar - 1.0) <= 0.01, (name, peak_planar, peak_3d)
    # Out of the mid-sagittal plane nothing moves.
    assert np.max(np.abs(np.asarray(s["omega"])[:, [0, 2]])) < 1e-9


@pytest.mark.slow
def test_gradient_matches_central_differences(reduction):
    """The derivative of (head pitch rate + 1e3 x brain offset^2 at 12 ms) along one
    direction in the parameters (ram-cap stiffness and head pitch inertia scaled
    together), by forward-mode autodiff through the adaptive Tsit5 solve in the same
    program as the forward (reverse mode through :class:`Tsit5Solver` gave the same
    digits, docs/model.md section 16.5), equals central differences of that program."""
    matrix, index, _, model = reduction
    model = _with_inert_elements(model, 25)
    speed = matrix.speed_m_s[index]
    stiffness, inertia = model.ram_cap.stiffness_N_m, model.head_inertia_kg_m2

    def scaled(scale):
        return eqx.tree_at(
            lambda m: (m.ram_cap.stiffness_N_m, m.head_inertia_kg_m2), model, (stiffness * scale, inertia * scale)
        )

    def objective(samples):
        return samples["omega_tangent"][-1, 1] + 1e3 * samples["delta_tangent"][-1] ** 2

    direction = eqx.tree_at(
        lambda m: (m.ram_cap.stiffness_N_m, m.head_inertia_kg_m2), _no_tangent(model), (stiffness, inertia)
    )
    samples, tangent = _solve_with_tangent(model, model.initial_state(speed), direction)
    delta, rate = samples["delta_tangent"][-1], tangent["delta_tangent"][-1]
    derivative = float(tangent["omega_tangent"][-1, 1] + 2e3 * delta * rate)
    step = 1e-3  # truncation ~1e-6 relative; the solver's noise over 2 steps ~1e-5
    plus, minus = (float(objective(_solve(scaled(1.0 + h), model.initial_state(speed)))) for h in (step, -step))
    assert abs(derivative) > 1e-3 * abs(float(objective(samples)))  # the direction does move the objective
    assert derivative == pytest.approx((plus - minus) / (2 * step), rel=1e-3)


# --- the fixed-step RK4 solver on the 3-D model ---------------------------------------

RK4_TIGHT = FixedStepRK4Solver(
    duration_s=TIGHT.duration_s,
    num_samples=TIGHT.num_samples,
    steps_per_sample=round(TIGHT.duration_s / (TIGHT.num_samples - 1) / FIXED_STEP_SOLVER_3D.step_s),
)
"""``FIXED_STEP_SOLVER_3D``'s step on ``TIGHT``'s sample grid, so that the two solvers' samples pair up."""
RK4_PEAK_TOLERANCE = 4.6e-5
"""The adaptive solver's worst peak error on the 24 tests (rtol 1e-6, benchmarks/RESULTS.md):
the fixed step may not be less accurate than the default it replaced."""


@eqx.filter_jit
def _rk4_samples(model, y0):
    solution = RK4_TIGHT.solve(model, y0, _observe(model))
    return solution.samples | {"succeeded": solution.succeeded}


def _peak_norms(samples):
    return {key: np.max(np.linalg.norm(np.asarray(samples[key]), axis=1)) for key in ("accel", "omega", "alpha")}


@pytest.mark.slow
def test_rk4_matches_the_tight_adaptive_solve_and_closes_the_energy_balance(oblique):
    """The NFL test D at 9.3 m/s under :class:`FixedStepRK4Solver` at
    ``FIXED_STEP_SOLVER_3D``'s step: the peaks of linear acceleration, angular velocity and acceleration agree with
    the rtol 1e-8 Tsit5 solve within :data:`RK4_PEAK_TOLERANCE`, and the fixed-step
    solve, which integrates the energy accumulators, holds momentum along the rail and
    the energy balance within 1e-6 as the adaptive check does."""
    model, speed = oblique
    y0 = model.initial_state(speed)
    reference, s = _solve(model, y0), _rk4_samples(model, y0)
    assert bool(s["succeeded"])
    np.testing.assert_allclose(RK4_TIGHT.sample_times_s(), np.asarray(TIGHT.sample_times_s()), rtol=1e-12)
    ours, theirs = _peak_norms(s), _peak_norms(reference)
    for key in ours:
        assert abs(ours[key] / theirs[key] - 1.0) <= RK4_PEAK_TOLERANCE, (key, ours[key], theirs[key])
    initial_momentum = float(model.ram_mass_kg * speed)
    assert _relative_drift(np.asarray(s["momentum"])[:, 0], initial_momentum) <= 1e-6
    assert _relative_drift(s["energy_J"], float(s["energy_J"][0])) <= 1e-6


# --- MuJoCo: the same bodies and joints under the same prescribed forces --------------

HEAD_INERTIA = np.array([[0.016, 0.0, 0.0006], [0.0, 0.022, 0.0], [0.0006, 0.0, 0.017]])
SHELL_INERTIA = np.array([[0.020, 0.002, -0.001], [0.002, 0.026, 0.0015], [-0.001, 0.0015, 0.018]])
OC_FROM_CG = np.array([-0.01, 0.0, -0.065])
FORCE_POINT = np.array([0.09, 0.03, -0.04])  # where the force history acts on the head (head axes)
SHELL_POINT = np.array([0.05, -0.08, 0.06])
BEND_K, SHEAR_K, AXIAL_K = 40.0, 5.0e4, 2.0e5
PULSE_S, DURATION_S = 0.01, 0.03


def _head_force(t):
    """A 3 kN half-sine over 10 ms along a fixed oblique direction [N]."""
    direction = np.array([-0.8, 0.36, 0.48])
    return 3000.0 * np.sin(np.pi * min(t, PULSE_S) / PULSE_S) * (t < PULSE_S) * direction


def _shell_load(t):
    """Force [N] at SHELL_POINT and torque [N m] on the shell, world axes."""
    force = 200.0 * np.array([np.sin(300 * t), np.cos(170 * t), 0.5])
    torque = np.array([2.0 * np.cos(90 * t), -1.5, 1.0 * np.sin(250 * t)])
    return force, torque


def _linear_joint():
    law = NeckBendingLaw(BEND_K, 0.0, 0.0, 1.0)
    neck = eqx.tree_at(
        lambda hn: (hn.sagittal, hn.lateral, hn.shear_stiffness_N_m, hn.shear_damping_N_s_m),
        HybridIIIHeadNeck.from_toml(),
        (SagittalNeck(law, law), law, jnp.asarray(SHEAR_K), jnp.asarray(0.0)),
    )
    return OccipitalJoint(neck, law, AXIAL_K, 0.0)


def _helmetopt_histories(times):
    """The same system assembled from helmetopt's rigid-body and joint pieces."""
    joint = _linear_joint()
    head, shell = RigidBody(4.54, HEAD_INERTIA), RigidBody(2.0, SHELL_INERTIA)

    def field(t, y, args):
        carriage_x, carriage_v, head_state, shell_state = y
        rot = rotation_matrix(head_state.rotation.orientation)
        oc = point_position_m(head_state.translation, head_state.rotation, jnp.asarray(OC_FROM_CG))
        oc_rate = point_velocity_m_s(head_state.translation, head_state.rotation, jnp.asarray(OC_FROM_CG))
        anchor = jnp.asarray(OC_FROM_CG) + jnp.stack([carriage_x, 0.0, 0.0])
        neck_force = -joint.translational_force_N(oc - anchor, oc_rate - jnp.stack([carriage_v, 0.0, 0.0]))
        bending, _, _ = joint.bending_torque_N_m(
            head_state.rotation.orientation, head_state.rotation.angular_velocity_rad_s
        )
        applied = _pulse(t)
        torque = jnp.cross(rot @ OC_FROM_CG, neck_force) + jnp.cross(rot @ FORCE_POINT, applied) + rot @ bending
        shell_force, shell_torque = _shell_pulse(t)
        shell_rot = rotation_matrix(shell_state.rotation.orientation)
        return (
            carriage_v,
            -neck_force[0] / 17.7,
            head.rate(head_state, neck_force + applied, torque),
            shell.rate(shell_state, shell_force, shell_torque + jnp.cross(shell_rot @ SHELL_POINT, shell_force)),
        )

    def _pulse(t):
        direction = jnp.asarray([-0.8, 0.36, 0.48])
        phase = jnp.minimum(t, PULSE_S) / PULSE_S
        return 3000.0 * jnp.sin(jnp.pi * phase) * (t < PULSE_S) * direction

    def _shell_pulse(t):
        force = 200.0 * jnp.stack([jnp.sin(300 * t), jnp.cos(170 * t), 0.5])
        torque = jnp.stack([2.0 * jnp.cos(90 * t), -1.5, 1.0 * jnp.sin(250 * t)])
        return force, torque

    zero = jnp.zeros(3)
    y0 = (
        jnp.zeros(()),
        jnp.zeros(()),
        RigidBodyState(TranslationState(zero, zero), RotationState(jnp.asarray([1.0, 0, 0, 0]), zero)),
        RigidBodyState(
            TranslationState(zero, zero), RotationState(jnp.asarray([1.0, 0, 0, 0]), jnp.asarray([20.0, -35.0, 50.0]))
        ),
    )
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        DURATION_S,
        1e-6,
        y0,
        saveat=diffrax.SaveAt(ts=jnp.asarray(times)),
        stepsize_controller=diffrax.PIDController(rtol=1e-10, atol=1e-12, jump_ts=jnp.asarray([PULSE_S])),
        max_steps=100000,
    )
    _, _, head_states, shell_states = solution.ys
    return np.asarray(head_states.rotation.angular_velocity_rad_s), np.asarray(
        shell_states.rotation.angular_velocity_rad_s
    )


def _full_inertia(tensor):
    return f"{tensor[0, 0]} {tensor[1, 1]} {tensor[2, 2]} {tensor[0, 1]} {tensor[0, 2]} {tensor[1, 2]}"


def _mujoco_histories(times, step_s=1e-5):
    mujoco = pytest.importorskip("mujoco")
    cg = -OC_FROM_CG
    xml = f"""
<mujoco>
  <option timestep="{step_s}" gravity="0 0 0" integrator="RK4"/>
  <worldbody>
    <body name="carriage">
      <joint name="rail" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="17.7" diaginertia="1 1 1"/>
      <body name="head">
        <joint type="slide" axis="1 0 0" stiffness="{SHEAR_K}"/>
        <joint type="slide" axis="0 1 0" stiffness="{SHEAR_K}"/>
        <joint type="slide" axis="0 0 1" stiffness="{AXIAL_K}"/>
        <joint name="oc" type="ball" stiffness="{BEND_K}"/>
        <inertial pos="{cg[0]} {cg[1]} {cg[2]}" mass="4.54" fullinertia="{_full_inertia(HEAD_INERTIA)}"/>
      </body>
    </body>
    <body name="shell" pos="1 0 0">
      <freejoint name="free"/>
      <inertial pos="0 0 0" mass="2.0" fullinertia="{_full_inertia(SHELL_INERTIA)}"/>
    </body>
  </worldbody>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    head_id, shell_id = model.body("head").id, model.body("shell").id
    oc_dof, free_dof = model.joint("oc").dofadr[0], model.joint("free").dofadr[0]
    data.qvel[free_dof + 3 : free_dof + 6] = [20.0, -35.0, 50.0]
    head_omega, shell_omega = [], []
    samples = iter(times)
    next_time = next(samples)
    while True:
        if data.time >= next_time - 0.5 * step_s:
            head_omega.append(data.qvel[oc_dof : oc_dof + 3].copy())
            shell_omega.append(data.qvel[free_dof + 3 : free_dof + 6].copy())
            next_time = next(samples, None)
            if next_time is None:
                break
        middle = data.time + 0.5 * step_s  # loads held over a step: take them at its middle
        mujoco.mj_kinematics(model, data)
        head_rot = data.xmat[head_id].reshape(3, 3)
        force = _head_force(middle)
        arm = head_rot @ FORCE_POINT  # FORCE_POINT is from the CG, where xfrc_applied acts
        data.xfrc_applied[head_id] = np.concatenate([force, np.cross(arm, force)])
        shell_rot = data.xmat[shell_id].reshape(3, 3)
        shell_force, shell_torque = _shell_load(middle)
        data.xfrc_applied[shell_id] = np.concatenate(
            [shell_force, shell_torque + np.cross(shell_rot @ SHELL_POINT, shell_force)]
        )
        mujoco.mj_step(model, data)
    return np.asarray(head_omega), np.asarray(shell_omega)


@pytest.mark.slow
def test_rigid_body_dynamics_agree_with_mujoco():
    """Head on the OC joint (linear isotropic bending spring, shear and axial springs) on
    the sliding carriage, struck by an oblique 3 kN half-sine at an off-centre point, and
    a free shell with a full inertia tensor tumbling under a force and a torque history:
    body-frame angular velocity histories from helmetopt's bodies and joint and from
    MuJoCo agree within 0.5 % of their peaks."""
    times = np.linspace(0.0, DURATION_S, 61)
    head_mj, shell_mj = _mujoco_histories(times)
    head, shell = _helmetopt_histories(times)
    for ours, theirs in ((head, head_mj), (shell, shell_mj)):
        peak = np.max(np.linalg.norm(theirs, axis=1))
        assert np.max(np.abs(ours - theirs)) <= 0.005 * peak
    assert np.max(np.linalg.norm(head, axis=1)) > 10.0  # the head did turn


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["flexion", "extension"])
def test_neck_certification_passes_on_the_3d_joint(mode, matrix):
    """The 572.33 pendulum on the 3-D head and OC joint (3-D OC spring with its ASSUMED
    axial stiffness, the head's inertia tensor): every corridor quantity inside its
    bounds, and within a few per cent of the planar test's values."""
    from helmetopt.scenarios.impactor3d_build import head_inertia, occipital_joint
    from helmetopt.scenarios.neck_pendulum import certification_report, load_pendulum_test
    from helmetopt.scenarios.neck_pendulum3d import certification_report3d

    data = load_impactor3d_data()
    test = load_pendulum_test(mode)
    spatial = certification_report3d(occipital_joint(matrix, data), head_inertia(data), test)
    assert spatial["inside_corridor"], spatial["checks"]
    planar = certification_report(matrix.head_neck, test)["measured"]
    for key in ("peak_rotation_deg", "peak_moment_N_m"):
        assert spatial["measured"][key] == pytest.approx(planar[key], rel=0.05)


@pytest.mark.parametrize("helmet", ["liquid", "foam"])
def test_per_location_pads_carry_over_to_their_elements(helmet, matrix):
    """Each element's normal law is its region's planar pad scaled to the element's share
    of the engaged liner: at every stroke and rate, share x the location's pad force
    (no solve: a law-level check, so design files' per-location dampers carry over)."""
    from helmetopt.models.pads import FluidDamper
    from helmetopt.scenarios.impactor3d_build import element_share, liner_pads_from_tests, nearest_location

    data = load_impactor3d_data()
    per_test = helmet_pads(helmet, matrix)
    elements = liner_pads_from_tests(per_test, matrix, data)
    region = nearest_location(matrix, data)
    assert set(region.tolist()) == {matrix.location_names.index(name) for name in ("C", "D", "F", "R")}
    share = element_share(matrix, data)
    strokes, rates = np.linspace(0.0, 0.03, 7), np.linspace(0.5, 9.0, 7)
    for k in range(len(region)):
        location_pad = pad_for_test(per_test, int(region[k]) * 3)
        element_pad = pad_for_test(elements, k)
        assert float(element_pad.max_stroke_m) == float(location_pad.max_stroke_m)
        ours = jax.vmap(element_pad.force_N)(strokes, rates)
        theirs = share * jax.vmap(location_pad.force_N)(strokes, rates)
        np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), rtol=1e-12)
    if helmet == "liquid":  # the closed form for the head mass's share: M v^2 / (2 D) x share
        pad = pad_for_test(elements, 0)
        assert isinstance(pad, FluidDamper)
        speed, stroke = 6.0, 0.01
        remaining = float(pad.max_stroke_m) - stroke
        expected = share * 4.54 * speed**2 / (2 * float(pad.max_stroke_m))
        velocity = speed * np.sqrt(remaining / float(pad.max_stroke_m))  # on the design path
        assert float(pad.force_N(stroke, velocity)) == pytest.approx(expected, rel=0.01)


@pytest.mark.slow
def test_j211_scoring_matches_the_planar_scoring_on_a_planar_record(reduction):
    """The 3-D model's scorer (HIC15 on the resultant, BrIC and DAMAGE on three axes,
    the KTH network's MPS95) fed the planar model's record in J211 axes gives the
    planar scorer's numbers: one set of metrics for both models. Its smooth stand-ins
    (the optimiser's path) have finite derivatives equal to central differences along
    a scaling of the rotation record, which starts at rest (a norm at that zero made
    every gradient through the strain network NaN)."""
    from helmetopt.scenarios.impactor3d_score import score_kinematics3d
    from helmetopt.scenarios.matrix import head_kinematics_j211, score_impact

    matrix, index, pad, _ = reduction
    impactor = impactor_for_test(matrix, index, pad)
    trajectory = simulate_impact(impactor, matrix.speed_m_s[index], TIGHT)
    planar = eqx.filter_jit(score_impact)(trajectory, matrix.rotation_axis[index], impactor)  # faster than eager
    record = head_kinematics_j211(trajectory, matrix, index)

    @jax.jit
    def scored(scale, tangent):
        def score(s):
            return score_kinematics3d(
                HeadKinematics(
                    record.time_s,
                    record.linear_accel_g,
                    s * record.angular_velocity_rad_s,
                    s * record.angular_accel_rad_s2,
                )
            )

        return jax.jvp(score, (scale,), (tangent,))

    spatial, rates = scored(1.0, 1.0)
    for key in ("hic15", "bric", "damage", "mps95", "csdm15", "peak_angular_velocity_rad_s"):
        assert float(spatial[key]) == pytest.approx(float(getattr(planar, key)), rel=1e-9, abs=1e-12), key
    assert float(spatial["peak_linear_accel_g"]) == pytest.approx(float(planar.peak_linear_accel_g), rel=1e-9)
    step = 1e-6  # smooth aggregates: truncation ~ step^2; round-off ~1e-16 / step = 1e-10
    plus, minus = scored(1.0 + step, 0.0)[0], scored(1.0 - step, 0.0)[0]
    for key in ("smooth_mps95", "smooth_damage", "smooth_peak_angular_accel_rad_s2"):
        central = (float(plus[key]) - float(minus[key])) / (2 * step)
        assert np.isfinite(float(rates[key])) and abs(central) > 0, key
        assert float(rates[key]) == pytest.approx(central, rel=1e-4), key


def test_impact_models_name_the_two_models_behind_one_contract(matrix):
    """``evaluate_tests`` knows the planar and the 3-D model and refuses any other name
    (the two models' agreement is the planar reduction above)."""
    from helmetopt.scenarios.impact_models import IMPACT_MODELS, evaluate_tests

    assert IMPACT_MODELS == ("planar", "3d")
    with pytest.raises(ValueError, match="choose one of planar, 3d"):
        evaluate_tests("2d", matrix, helmet_pads("foam", matrix), "foam")
