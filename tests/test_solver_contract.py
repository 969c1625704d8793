"""The impact-solver contract (helmetopt.solvers.base): settings refused at construction,
records that rebuild their solver, and the batch layout that must not change a number."""

import dataclasses
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import helmetopt as ho
from helmetopt._validate import InputError
from helmetopt.scenarios.drop import PAD_PIECE_DROP_SETTINGS, REPORTING_DROP_SETTINGS, TRAINING_DROP_SETTINGS
from helmetopt.scenarios.drop_fast import DROP_BATCH_SOLVER, drop_peaks_batch, drop_peaks_fixed_step
from helmetopt.scenarios.matrix import BATCH_SOLVER, REPORTING_SOLVER
from helmetopt.solvers import (
    SOLVERS,
    AbstractImpactSolver,
    ExponentialDIRKSolver,
    FixedStepRK4Solver,
    Tsit5Solver,
    solver_from_record,
)
from helmetopt.solvers.adaptive import FULL_CHECKPOINT_MAX_STEPS


@pytest.mark.parametrize(
    "settings,needle",
    [
        ({"num_steps": 801, "save_every": 2}, "not a multiple of save_every"),
        ({"num_steps": 10, "save_every": 4}, "the last 2 steps"),
        ({"newton_iterations": 0}, "newton_iterations must be a whole number >= 1"),
        ({"first_stage_newton_iterations": 0}, "first_stage_newton_iterations must be a whole number >= 1"),
        ({"step_s": 0.0}, "step_s [s] must be > 0"),
        ({"step_s": -5e-5}, "step_s [s] must be > 0"),
        ({"step_s": math.nan}, "step_s [s] must be finite"),
        ({"num_steps": 0, "save_every": 1}, "num_steps must be a whole number >= 1"),
        ({"save_every": 0}, "save_every must be a whole number >= 1"),
        ({"newton_iterations": True}, "newton_iterations must be a whole number"),
    ],
)
def test_fixed_step_solver_refuses_inconsistent_settings(settings, needle):
    with pytest.raises(InputError, match="ExponentialDIRKSolver") as error:
        ExponentialDIRKSolver(**settings)
    assert needle in str(error.value)


def test_a_fractional_step_count_is_refused():
    # Under the suite's runtime type checks (beartype) the annotation refuses it first.
    with pytest.raises((InputError, TypeError), match="num_steps"):
        ExponentialDIRKSolver(num_steps=800.0)


@pytest.mark.parametrize(
    "cls,settings,needle",
    [
        (Tsit5Solver, {"rtol": 0.0}, "rtol must be > 0"),
        (Tsit5Solver, {"atol": -1e-10}, "atol must be > 0"),
        (Tsit5Solver, {"duration_s": 0.0}, "duration_s [s] must be > 0"),
        (Tsit5Solver, {"num_samples": 0}, "num_samples must be a whole number >= 1"),
        (Tsit5Solver, {"first_sample_s": -1e-3}, "first_sample_s [s] must be >= 0"),
        (Tsit5Solver, {"first_sample_s": 0.04, "duration_s": 0.03}, "is past duration_s"),
        (Tsit5Solver, {"initial_step_s": 0.0}, "initial_step_s [s] must be > 0"),
        (Tsit5Solver, {"max_steps": 0}, "max_steps must be a whole number >= 1"),
        (FixedStepRK4Solver, {"duration_s": 0.0}, "duration_s [s] must be > 0"),
        (FixedStepRK4Solver, {"num_samples": 1}, "num_samples must be a whole number >= 2"),
        (FixedStepRK4Solver, {"steps_per_sample": 0}, "steps_per_sample must be a whole number >= 1"),
    ],
)
def test_sampling_solvers_refuse_inconsistent_settings(cls, settings, needle):
    with pytest.raises(InputError, match=cls.__name__) as error:
        cls(**settings)
    assert needle in str(error.value)


def _final_solver_classes(cls):
    for sub in cls.__subclasses__():
        # helmetopt's own: the benchmarks' baselines subclass the contract too.
        if not sub.__abstractmethods__ and sub.__module__.startswith("helmetopt."):
            yield sub
        yield from _final_solver_classes(sub)


def test_every_final_solver_can_be_rebuilt_from_a_record():
    assert set(_final_solver_classes(AbstractImpactSolver)) == set(SOLVERS.values())


@pytest.mark.parametrize(
    "solver",
    [
        BATCH_SOLVER,
        REPORTING_SOLVER,
        DROP_BATCH_SOLVER,
        ExponentialDIRKSolver(step_s=2.5e-5, num_steps=12, save_every=3, newton_iterations=3),
        FixedStepRK4Solver(),
        FixedStepRK4Solver(duration_s=0.012, num_samples=61, steps_per_sample=7),
        Tsit5Solver(),
        Tsit5Solver(duration_s=0.05, num_samples=11, first_sample_s=0.01, rtol=1e-9, atol=1e-12, max_steps=99),
        REPORTING_DROP_SETTINGS.solver(),
        TRAINING_DROP_SETTINGS.solver(),
        PAD_PIECE_DROP_SETTINGS.solver(),
    ],
    ids=lambda solver: type(solver).__name__,
)
def test_a_solver_record_round_trips_every_setting_through_json(solver):
    record = json.loads(json.dumps(solver.record()))
    rebuilt = solver_from_record(record)
    assert type(rebuilt) is type(solver)
    for field in dataclasses.fields(solver):
        assert getattr(rebuilt, field.name) == getattr(solver, field.name), field.name
    assert record["name"] == type(solver).__name__ and record["scheme"] == solver.scheme
    assert record["step_s"] == (None if isinstance(solver, Tsit5Solver) else solver.step_s)


def test_a_record_naming_no_solver_or_missing_a_setting_is_refused():
    with pytest.raises(InputError, match="unknown solver 'Euler'"):
        solver_from_record({"name": "Euler"})
    record = BATCH_SOLVER.record()
    del record["save_every"]
    with pytest.raises(InputError, match="lacks save_every"):
        solver_from_record(record)


def test_the_fixed_step_batch_layout_gives_each_drop_its_own_peaks():
    # batch_peaks puts the drops on the last axis of one state array; each drop's peaks
    # must be those of its own solve (peaks), to rounding. 40 steps keep it cheap.
    head = ho.THIM.anterior_posterior()
    drop = ho.DropImpact(head, ho.FluidDamper.constant_force(head.total_mass_kg, 0.04))
    solver = ExponentialDIRKSolver(step_s=5e-5, num_steps=40, save_every=2, newton_iterations=1)
    speeds = jnp.asarray([4.0, 9.3, 6.1])
    batch = eqx.filter_jit(drop_peaks_batch)(drop, speeds, solver)
    one_by_one = [eqx.filter_jit(drop_peaks_fixed_step)(drop, speed, solver) for speed in speeds]
    for name in ("max_relative_displacement_m", "peak_force_N", "stroke_used_m"):
        expected = [float(getattr(peaks, name)) for peaks in one_by_one]
        np.testing.assert_allclose(np.asarray(getattr(batch, name)), expected, rtol=1e-12, err_msg=name)
    # Different speeds, different peaks: the layout cannot hide a mix-up of the drops.
    assert len(set(np.asarray(batch.peak_force_N).tolist())) == 3


class _Oscillator:
    """``x'' = -x``: the smallest contact model (no contacts), exact solution ``cos t``."""

    def vector_field(self, t, y, args):
        return {"x": y["v"], "v": -y["x"]}

    def contact_strokes_m(self, y):
        return jnp.zeros(1)

    contact_rates_m_s = contact_strokes_m

    def contact_forces_N(self, strokes_m, rates_m_s):
        return jnp.zeros(1)


def test_rk4_is_fourth_order_and_hands_the_observation_the_carried_derivative():
    # One period of x'' = -x from x = 1: halving the step divides the error by 2^4 (to
    # within 10 %), and the derivative solve_with_rates hands over is the vector field's
    # at the sampled state (a = -x exactly, not a difference of states).
    errors = []
    for steps in (10, 20):
        solver = FixedStepRK4Solver(duration_s=2 * np.pi, num_samples=11, steps_per_sample=steps)
        solution = solver.solve_with_rates(
            _Oscillator(), {"x": jnp.asarray(1.0), "v": jnp.asarray(0.0)}, lambda y, rate, forces: {"a": rate["v"], **y}
        )
        assert bool(solution.succeeded)
        errors.append(float(jnp.max(jnp.abs(solution.samples["x"] - np.cos(solver.sample_times_s())))))
        np.testing.assert_allclose(np.asarray(solution.samples["a"]), -np.asarray(solution.samples["x"]), rtol=1e-15)
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.1)


class _HarmonicOscillator(eqx.Module):
    """``x'' = -k x`` with the stiffness ``k`` [1/s^2] a leaf, so reverse mode reaches it."""

    stiffness: jax.Array

    def vector_field(self, t, y, args):
        return {"x": y["v"], "v": -self.stiffness * y["x"]}


def test_an_adaptive_solve_that_keeps_every_step_differentiates_exactly():
    """A solve whose step limit is at most ``FULL_CHECKPOINT_MAX_STEPS`` keeps every
    step's state for reverse mode (a larger limit keeps diffrax's default checkpoints),
    and its derivative is exact: d x(T) / d k of ``x'' = -k x`` from x = 1 at rest,
    through :meth:`Tsit5Solver.solve_segment`, is the closed form
    ``-sin(sqrt(k) T) T / (2 sqrt(k))`` (x = cos(sqrt(k) t)) within 1e-8 relative, about
    100 times the solve's own error at rtol 1e-10 over ~2.5 periods. (The recomputing
    default is checked against central differences where a gradient goes through a longer
    limit: tests/test_drop_gradients.py's drops; benchmarks/bench_drop_adjoint.py compares the two.)"""
    assert Tsit5Solver(max_steps=2 * FULL_CHECKPOINT_MAX_STEPS)._checkpoints() is None
    solver = Tsit5Solver(rtol=1e-10, atol=1e-12, max_steps=FULL_CHECKPOINT_MAX_STEPS)
    assert solver._checkpoints() == FULL_CHECKPOINT_MAX_STEPS
    stiffness, end_s = 4.0, 8.0

    def final_x(k):
        at_rest = {"x": jnp.asarray(1.0), "v": jnp.asarray(0.0)}
        return solver.solve_segment(_HarmonicOscillator(k), at_rest, 0.0, end_s).final_state["x"]

    exact = -math.sin(math.sqrt(stiffness) * end_s) * end_s / (2 * math.sqrt(stiffness))
    assert float(jax.jit(jax.grad(final_x))(jnp.asarray(stiffness))) == pytest.approx(exact, rel=1e-8)
