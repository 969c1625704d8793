"""Force optimal control on THIM: exact transcription, JAX vs CasADi, degeneracy, CLI."""

import json
import sys

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from png_file import is_png
from readme_examples import run_commands

import helmetopt  # noqa: F401  (float64)
from helmetopt import InputError
from helmetopt.cli.main import main
from helmetopt.models.head import THIM, RigidHead
from helmetopt.optimize.auglag import AugmentedLagrangian
from helmetopt.optimize.ocp import ForceOCP, ImpactCase
from helmetopt.optimize.ocp_variants import OBJECTIVES, Delta, Paper
from helmetopt.optimize.zoh import constant_force_N, energy_partition, free_response_map, simulate_zoh

HEAD = THIM.anterior_posterior()


def _diffrax_zoh(head, speed, forces, final_time):
    """Reference: adaptive Tsit5 with the held force, restarted at each switch."""
    nodes = jnp.linspace(0.0, final_time, len(forces) + 1)

    def field(t, y, args):
        index = jnp.clip(jnp.searchsorted(nodes, t, side="right") - 1, 0, len(forces) - 1)
        return head.vector_field(y, forces[index])

    controller = diffrax.PIDController(rtol=1e-12, atol=1e-15, jump_ts=nodes)
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        0.0,
        final_time,
        final_time / 1000,
        head.initial_state(speed),
        saveat=diffrax.SaveAt(ts=nodes),
        stepsize_controller=controller,
        max_steps=100000,
    )
    return solution.ys


@pytest.mark.slow
def test_zoh_step_matches_adaptive_integration():
    forces = jnp.array([800.0, 2500.0, 0.0, 4000.0, 1200.0])
    exact = simulate_zoh(HEAD, 7.4, forces, 0.012)
    reference = _diffrax_zoh(HEAD, 7.4, forces, 0.012)
    scale = jnp.array([0.05, 0.05, 0.05, 7.4, 7.4])
    assert jnp.max(jnp.abs(exact - reference) / scale) < 1e-9


@pytest.mark.parametrize("head", [HEAD, RigidHead(4.54)], ids=["thim", "rigid"])
def test_linear_rows_and_state_scale_follow_the_head_methods(head):
    """What the CasADi reference reads instead of indexing states: each row reproduces
    its method on an arbitrary state, and the scale puts velocities where the head
    keeps them (first contact at v over the scale (1 m, v) is first contact at 1 m/s)."""
    state = jnp.asarray(np.random.default_rng(0).normal(size=head.state_size))
    for quantity in (
        head.skull_position_m,
        head.skull_velocity_m_s,
        head.bulk_velocity_m_s,
        head.centre_of_mass_velocity_m_s,
        head.relative_displacement_m,
        head.spring_deflection_m,
    ):
        assert float(head.linear_row(quantity) @ state) == pytest.approx(float(quantity(state)), rel=1e-14, abs=1e-15)
    np.testing.assert_array_equal(head.initial_state(7.4) / head.state_scale(1.0, 7.4), head.initial_state(1.0))
    assert float(head.skull_position_m(head.state_scale(0.03, 7.4))) == 0.03


def test_free_response_map_is_the_matrix_exponential():
    powers = free_response_map(HEAD, 0.02, 10)
    a, _ = HEAD.state_matrices()
    expected = np.stack([scipy.linalg.expm(np.asarray(a) * 0.002 * j) for j in range(1, 11)])
    np.testing.assert_allclose(powers, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("speed, stroke", [(5.5, 0.05), (9.3, 0.03)])
def test_constant_force_stops_head_exactly_at_stroke(speed, stroke):
    head, n = THIM.lateral(), 7
    forces = jnp.full(n, constant_force_N(head, speed, stroke))
    final = simulate_zoh(head, speed, forces, 2 * stroke / speed)[-1]
    masses = jnp.array([head.skull_mass_kg, head.brain_mass_kg])
    centre_of_mass_position = masses @ final[:2] / head.total_mass_kg
    assert centre_of_mass_position == pytest.approx(stroke, rel=1e-12)
    assert head.centre_of_mass_velocity_m_s(final) == pytest.approx(0.0, abs=1e-12 * speed)


def test_energy_partition_closes_and_matches_dissipation_integral():
    forces = jnp.array([3000.0, 2000.0, 2500.0, 2600.0])
    fine = jnp.repeat(forces, 200)
    states = simulate_zoh(HEAD, 7.4, fine, 0.012)
    parts = energy_partition(HEAD, states, fine)
    assert parts.force + parts.brain_dampers + parts.residual == pytest.approx(1.0, abs=1e-12)
    power = jax.vmap(HEAD.dissipation_power_W)(states)
    dissipated = jnp.trapezoid(power, dx=0.012 / len(fine)) / HEAD.mechanical_energy_J(states[0])
    assert parts.brain_dampers == pytest.approx(float(dissipated), rel=1e-4)


def test_augmented_lagrangian_finds_an_active_bound_and_its_multipliers():
    # min (z0 - 2)^2 + (z1 + 1)^2 s.t. z0 + z1 = 2, z1 >= 0: the line's minimum z1 = -0.5
    # is cut off, so z = (2, 0) with KKT multipliers lambda = 0, mu = 2.
    result = eqx.filter_jit(AugmentedLagrangian().minimise)(
        lambda z: (z[0] - 2) ** 2 + (z[1] + 1) ** 2,
        lambda z: (jnp.stack([z[0] + z[1] - 2]), jnp.stack([-z[1]])),
        jnp.array([0.0, 1.0]),
    )
    np.testing.assert_allclose(result.z, [2.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(result.equality_multipliers, [0.0], atol=1e-6)
    np.testing.assert_allclose(result.inequality_multipliers, [2.0], rtol=1e-6)
    assert float(result.max_violation) < 1e-9


def test_bad_input_is_rejected_with_one_line_errors(unchecked_types):
    with pytest.raises(InputError, match="impact speed"):
        ImpactCase(HEAD, -1.0, 0.05)
    with pytest.raises(InputError, match="stroke"):
        ImpactCase(HEAD, 5.0, 0.0)
    with pytest.raises(InputError, match="positive integer"):
        ForceOCP(num_intervals=0)
    with pytest.raises(InputError, match="formulation"):
        ForceOCP(formulation="fmincon")


def test_impulsive_stop_is_flagged_degenerate_and_constant_force_is_not():
    case = ImpactCase(HEAD, 7.4, 0.05)
    problem = ForceOCP(formulation=Paper(), objective=Delta(), num_intervals=1)
    summarise = eqx.filter_jit(problem.summarise)
    dt = 1e-4  # stop the 0.45 kg skull alone in 0.1 ms: the paper formulation's optimum
    impulsive = summarise(case, jnp.array([float(HEAD.skull_mass_kg) * 7.4 / dt]), dt)
    assert bool(impulsive.degenerate) and bool(impulsive.final_time_collapsed) and bool(impulsive.force_spike)
    assert float(impulsive.brain_momentum_fraction) > 0.8
    steady = summarise(case, jnp.array([float(case.constant_force_N)]), float(case.stopping_time_s))
    assert not bool(steady.degenerate)


def test_paper_formulation_collapses_under_ipopt_and_is_reported():
    casadi_ref = pytest.importorskip("helmetopt.optimize.casadi_ref")
    pytest.importorskip("casadi")
    solution = casadi_ref.solve_casadi(
        ForceOCP(formulation=Paper(), objective=Delta(), num_intervals=20), ImpactCase(HEAD, 5.5, 0.05)
    )
    assert bool(solution.degenerate) and bool(solution.final_time_collapsed)
    # The max over [0, t_f] hides the brain-skull motion after t_f, where nothing constrains it.
    assert float(solution.max_relative_displacement_m) > 5 * float(solution.objective_m)


# One case keeps the suite short: the paper's shortest stop (front head, 9.3 m/s, 30 mm) at
# the benchmark's N = 40, whose elastic optimum holds the force at zero in the second
# interval. The benchmark checks all 12 cases (benchmarks/bench_ocp.py, RESULTS.md).
AGREEMENT_CASES = [("ap", 9.3, 0.03)]
NODES = 40


@pytest.fixture(scope="module")
def agreement():
    casadi_ref = pytest.importorskip("helmetopt.optimize.casadi_ref")
    pytest.importorskip("casadi")
    cases = [
        ImpactCase(THIM.anterior_posterior() if d == "ap" else THIM.lateral(), v, s) for d, v, s in AGREEMENT_CASES
    ]
    results = {}
    for objective in ("delta", "elastic"):
        problem = ForceOCP(objective=OBJECTIVES[objective](), num_intervals=NODES)
        # Batches of one share one compilation with the CLI test below.
        results[objective] = [(_solve_one(problem, case), casadi_ref.solve_casadi(problem, case)) for case in cases]
    return results


def _solve_one(problem, case):
    solution = problem.solve_batch(jax.tree.map(lambda leaf: leaf[None], case))
    return jax.tree.map(lambda leaf: leaf[0], solution)


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["delta", "elastic"])
def test_jax_and_casadi_optima_agree(agreement, objective):
    for ours, reference in agreement[objective]:
        assert bool(ours.converged) and bool(reference.converged)
        assert float(ours.objective_m) == pytest.approx(float(reference.objective_m), rel=5e-3)
        assert float(ours.objective_m) <= float(ours.constant_force_objective_m) * (1 + 1e-6)


@pytest.mark.slow
def test_elastic_force_profiles_agree(agreement):
    for ours, reference in agreement["elastic"]:
        difference = jnp.linalg.norm(ours.force_N - reference.force_N) / jnp.linalg.norm(reference.force_N)
        # The bar is 5 %; the solvers agree to ~1e-8 here, and 0.1 % still catches a
        # force that has not reached its zero bound (the softplus parameterisation was 6 % off).
        assert float(difference) < 1e-3


@pytest.mark.slow
def test_delta_optimum_sits_on_the_creep_bound(agreement):
    for ours, reference in agreement["delta"]:
        assert float(reference.objective_m) >= float(reference.creep_bound_m) * (1 - 1e-6)
        assert float(ours.objective_m) == pytest.approx(float(ours.creep_bound_m), rel=5e-3)


def test_cli_json_keys_and_plot(capsys, tmp_path, monkeypatch):
    from helmetopt.io import plots

    drawn = {}

    def record(path, time_s, force_N, constant_force_N, stopping_time_s, title):
        drawn.update(time_s=time_s, force_N=force_N, constant_force_N=constant_force_N, stop_s=stopping_time_s)
        real(path, time_s, force_N, constant_force_N, stopping_time_s, title)

    real = plots.plot_ocp_force
    monkeypatch.setattr(plots, "plot_ocp_force", record)
    argv = ["ocp", "--direction", "lr", "--speed", "5.5", "--stroke", "0.05", "--nodes", str(NODES), "--json"]
    assert main([*argv, "--plot", str(tmp_path)]) == 0
    payload = json.loads(capsys.readouterr().out)
    png = tmp_path / "ocp_force.png"
    assert payload["plot_file"] == str(png)
    assert is_png(png, min_bytes=10_000)
    # The profile drawn is the one reported, against M v0^2 / (2D) held for 2D / v0.
    assert drawn["force_N"].tolist() == payload["force_N"] and drawn["time_s"].tolist() == payload["time_s"]
    assert drawn["constant_force_N"] == pytest.approx((0.25 + 4.09) * 5.5**2 / (2 * 0.05), rel=1e-12)
    assert drawn["stop_s"] == pytest.approx(2 * 0.05 / 5.5, rel=1e-12)
    for key in [
        "objective_m",
        "max_relative_displacement_m",
        "max_spring_deflection_m",
        "creep_bound_m",
        "t_f_s",
        "force_N",
        "time_s",
        "energy_fraction",
        "constant_force_objective_m",
        "solve_time_s",
        "converged",
        "head",
    ]:
        assert key in payload
    assert set(payload["energy_fraction"]) == {"force", "brain_dampers", "residual"}
    assert set(payload["head"]) >= {"skull_mass_kg", "brain_mass_kg", "k1_N_m", "c1_N_s_m", "c2_N_s_m", "model"}
    assert len(payload["force_N"]) == NODES and len(payload["time_s"]) == NODES + 1
    assert payload["converged"] is True and payload["objective_m"] <= payload["constant_force_objective_m"]


def test_cli_casadi_missing_gives_one_line_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "casadi", None)  # makes `import casadi` raise ImportError
    with pytest.raises(SystemExit) as exit_info:
        main(["ocp", "--direction", "ap", "--speed", "5.5", "--stroke", "0.05", "--solver", "casadi"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "pip install 'helmetopt[casadi]'" in error


@pytest.mark.parametrize("flag, value", [("--speed", "0"), ("--stroke", "-0.01"), ("--nodes", "0")])
def test_cli_rejects_non_positive_input(flag, value, capsys):
    args = {"--direction": "ap", "--speed": "5.5", "--stroke": "0.05", "--nodes": "10"}
    args[flag] = value
    with pytest.raises(SystemExit) as exit_info:
        main(["ocp", *[item for pair in args.items() for item in pair]])
    assert exit_info.value.code == 2
    expected = "nodes must be in 1..2000" if flag == "--nodes" else "must be > 0"
    assert expected in capsys.readouterr().err


@pytest.mark.slow
def test_the_readme_s_jax_ocps_run(capsys, tmp_path, monkeypatch):
    """The README's JAX-solver OCPs, on the program of test_cli_json_keys_and_plot (N = 40)."""
    monkeypatch.chdir(tmp_path)
    readable, plotted = run_commands("helmetopt ocp --direction ap --speed 7.4", capsys)
    assert "converged" in readable and is_png(tmp_path / "plots" / "ocp_force.png")
