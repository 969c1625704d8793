"""The optimisation loop: Adam with a warmup-cosine schedule, then optionally L-BFGS,
on an augmented Lagrangian when the study has constraints.

Each step is two compiled calls: :func:`evaluate_merit` (the metrics, objective, residuals
and gradient at the current design; only the trainable half of :func:`equinox.partition`
is differentiated, docs/model.md section 9) and the optimiser's update. The evaluation is
the expensive program, so it is the one compiled program for a problem's shapes:
:func:`design_metrics` reads the batch's metrics off it for calibrating the objective
(:func:`~helmetopt.optimize.problem.build_problem`) and for scoring designs with the
training batch, so neither compiles a forward pass of its own; it is traced once and
reused (``step_trace_count`` counts its traces).
Runs are deterministic: no randomness anywhere, so a resumed run repeats an
uninterrupted one step for step.

A checkpoint may be resumed with more iterations than the run that wrote it (an
extended run): it continues from the saved state and runs the extra ones. Adam's
learning-rate schedule belongs to the run that started the checkpoint (its
``adam_iterations`` is saved as ``schedule_iterations``), so extra Adam iterations past
that horizon run at the schedule's final rate (``final_learning_fraction`` of the peak)
instead of restarting the cosine; to restart it, start a new run from the design
(``helmetopt optimize --init design.json``).

Constraints (:class:`~helmetopt.optimize.constraints.DesignConstraints`) enter as the
augmented Lagrangian ``J + (rho/2) sum(max(0, g + mu/rho)^2 - (mu/rho)^2)``: the step
minimises it for fixed multipliers ``mu`` and penalty ``rho``, and every
``multiplier_every`` Adam iterations the loop updates ``mu <- max(0, mu + rho g)`` and
multiplies ``rho`` by ``penalty_growth`` if the worst violation has not fallen to a
quarter of its value at the previous update (N&W sec. 17.4, Framework 17.3, with a fixed
number of inner steps in place of an inner tolerance; each outer step restarts Adam's
moment estimates, as a new inner problem). ``mu`` and ``rho`` are arrays,
not static, so updating them reuses the compiled step. L-BFGS keeps them fixed: its
line search assumes one function. The best design is the lowest objective among
feasible iterates (every residual ``<= 0``), or the least infeasible if none is.
"""

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array

from .. import _interrupt
from .._programs import stored_jit
from .._validate import InputError, require_choice
from .auglag import inequality_penalty, updated_multipliers
from .batches import AbstractImpactBatch
from .checkpoint import PHASES, OptimizationInterrupted, load_checkpoint, save_checkpoint  # noqa: F401
from .constraints import DesignConstraints
from .liner_design import Design
from .objectives import DesignObjective


@dataclasses.dataclass(frozen=True)
class OptimizerSettings:
    """Optimiser options (every one is a config key under ``[optimizer]``).

    ``learning_rate`` is Adam's peak rate on the raw parameters, reached after
    ``warmup_iterations`` and decayed by a cosine to ``final_learning_fraction`` of it.
    A phase stops early once the objective changed by less than ``tolerance``
    (relative) over the last ``patience`` iterations (and, with constraints, every
    residual is feasible). ``constraint_penalty``, ``penalty_growth``,
    ``max_penalty`` and ``multiplier_every`` set the augmented Lagrangian (module
    docstring); they matter only when the study has constraints.
    """

    adam_iterations: int = 50
    learning_rate: float = 0.05
    warmup_iterations: int = 10
    final_learning_fraction: float = 0.05
    lbfgs_iterations: int = 0
    tolerance: float = 1e-5
    patience: int = 20
    log_every: int = 10
    checkpoint_every: int = 10
    constraint_penalty: float = 10.0
    penalty_growth: float = 2.0
    max_penalty: float = 1.0e4
    multiplier_every: int = 10

    def optimizer(self, phase: str) -> optax.GradientTransformationExtraArgs:
        """The phase's Optax transformation. The same object for every setting: Adam's
        learning rate is an array in its state (:meth:`learning_rate_at`, set by the loop
        before each step), so a run with another rate, warmup or iteration count reuses
        the compiled step, here and in the persistent compilation cache."""
        require_choice("optimizer phase", phase, PHASES)
        return {"adam": _ADAM, "lbfgs": _LBFGS}[phase]

    def iterations(self, phase: str) -> int:
        require_choice("optimizer phase", phase, PHASES)
        return {"adam": self.adam_iterations, "lbfgs": self.lbfgs_iterations}[phase]

    def learning_rate_at(self, iteration: int, schedule_iterations: int) -> float:
        """Adam's rate at ``iteration`` (0-based, within the phase): warmup from
        ``final_learning_fraction`` of the peak to ``learning_rate`` over
        ``warmup_iterations``, then a cosine back down to that fraction at
        ``schedule_iterations`` (the horizon of the run that started, which an extended
        run keeps), and flat after it (Optax's ``warmup_cosine_decay_schedule``)."""
        floor = self.learning_rate * self.final_learning_fraction
        schedule = optax.warmup_cosine_decay_schedule(
            init_value=floor,
            peak_value=self.learning_rate,
            warmup_steps=max(self.warmup_iterations, 1),
            decay_steps=max(schedule_iterations, self.warmup_iterations + 1),
            end_value=floor,
        )
        return float(schedule(iteration))


_ADAM = optax.inject_hyperparams(optax.adam)(learning_rate=1.0)
_LBFGS = optax.lbfgs()


def _with_learning_rate(opt_state: optax.OptState, learning_rate: float) -> optax.OptState:
    """Adam's state with its injected learning rate set to ``learning_rate``."""
    hyperparams = {**opt_state.hyperparams, "learning_rate": jnp.asarray(learning_rate, dtype=float)}
    return opt_state._replace(hyperparams=hyperparams)


_step_traces = 0


def step_trace_count() -> int:
    """How many times this process has traced the optimisation step's evaluation
    (:func:`evaluate_merit`): once per distinct (shapes, static settings), for the
    compiled program or for a stored one; equal settings and shapes reuse the trace.
    Counted by the traced function itself (Python runs only while JAX traces it)."""
    return _step_traces


def _merit(trainable, frozen, objective, constraints, multipliers, penalty, batch):
    """Augmented Lagrangian, with the objective, the residuals and the metrics as auxiliaries."""
    design = eqx.combine(trainable, frozen)
    metrics = batch.evaluate_design(design)
    value = objective.value(metrics, design, batch)
    residuals = constraints.residuals(metrics, design)
    return value + inequality_penalty(residuals, multipliers, penalty), (value, residuals, metrics)


class MeritEvaluation(eqx.Module):
    """The augmented Lagrangian at one design: its value ``merit``, the ``objective``, the
    constraint ``residuals``, the batch's per-test ``metrics`` and the merit's gradient in
    the trainable leaves."""

    merit: Array
    objective: Array
    residuals: Array
    metrics: dict[str, Array]
    grad: Design


@functools.partial(stored_jit, "evaluate-merit")
def _merit_fields(trainable, frozen, objective, constraints, multipliers, penalty, batch) -> dict:
    """:class:`MeritEvaluation`'s fields in plain containers (the gradient as its leaves),
    so that :func:`~helmetopt._programs.stored_jit` can keep the traced program."""
    global _step_traces
    _step_traces += 1
    (merit, (value, residuals, metrics)), grad = eqx.filter_value_and_grad(_merit, has_aux=True)(
        trainable, frozen, objective, constraints, multipliers, penalty, batch
    )
    grad_leaves = jax.tree.leaves(grad)
    return {"merit": merit, "objective": value, "residuals": residuals, "metrics": metrics, "grad": grad_leaves}


def evaluate_merit(trainable, frozen, objective, constraints, multipliers, penalty, batch) -> MeritEvaluation:
    """:class:`MeritEvaluation` at ``combine(trainable, frozen)``; ``multipliers`` [C] and
    ``penalty`` as :func:`merit_inputs` makes them, so that every caller shares one
    compiled program. With a program folder set (the command line's cache) the traced
    program is kept there, and a repeat run does not trace it again."""
    fields = _merit_fields(trainable, frozen, objective, constraints, multipliers, penalty, batch)
    grad = jax.tree.unflatten(jax.tree.structure(trainable), fields["grad"])
    return MeritEvaluation(fields["merit"], fields["objective"], fields["residuals"], fields["metrics"], grad)


def merit_inputs(multipliers, penalty) -> tuple[Array, Array]:
    """The augmented Lagrangian's multipliers [C] and penalty as :func:`evaluate_merit`
    takes them: float64 arrays, never weakly typed, so a Python float and an array give
    the same compiled program."""
    return jnp.asarray(multipliers, dtype=float), jnp.asarray(penalty, dtype=float)


def design_metrics(
    design: Design, spec: Design, objective, constraints: DesignConstraints, batch: AbstractImpactBatch
) -> dict[str, Array]:
    """The batch's per-test metrics of ``design``, from the optimisation step's own compiled
    evaluation (its gradient is computed and dropped: cheaper than compiling a forward pass
    for a few calls)."""
    trainable, frozen = eqx.partition(design, spec)
    count = constraints.count(batch.num_tests, design.num_regions, design.num_locations)
    multipliers, penalty = merit_inputs(np.zeros(count), 1.0)
    return evaluate_merit(trainable, frozen, objective, constraints, multipliers, penalty, batch).metrics


class StepResult(eqx.Module):
    """One step's output: the updated parameters and optimiser state, and at the
    parameters it started from the objective, the constraint residuals and the norm of
    the augmented Lagrangian's gradient."""

    trainable: Design
    opt_state: optax.OptState
    objective: Array
    residuals: Array
    grad_norm: Array


@eqx.filter_jit
def _update(evaluation, trainable, opt_state, frozen, objective, constraints, multipliers, penalty, batch, optimizer):
    grad = evaluation.grad
    updates, opt_state = optimizer.update(
        grad,
        opt_state,
        trainable,
        value=evaluation.merit,
        grad=grad,
        value_fn=lambda p: _merit(p, frozen, objective, constraints, multipliers, penalty, batch)[0],
    )
    return StepResult(
        eqx.apply_updates(trainable, updates),
        opt_state,
        evaluation.objective,
        evaluation.residuals,
        optax.tree.norm(grad),
    )


def _step(trainable, opt_state, frozen, objective, constraints, multipliers, penalty, batch, optimizer) -> StepResult:
    """Value, gradient and update: :func:`evaluate_merit`, then the optimiser's update in
    a compiled call of its own (small: Adam never calls ``value_fn``)."""
    evaluation = evaluate_merit(trainable, frozen, objective, constraints, multipliers, penalty, batch)
    return _update(
        evaluation, trainable, opt_state, frozen, objective, constraints, multipliers, penalty, batch, optimizer
    )


@dataclasses.dataclass
class LoopState:
    """Everything a resumed run needs: where it is, the parameters, optimiser state,
    Adam's schedule horizon (``schedule_iterations``), the ``adam_iterations`` the run
    was asked for when the state was saved, and the augmented Lagrangian's
    ``multipliers`` [C], ``penalty`` and the worst violation at its last update.
    ``best_violation`` is the worst residual of the best iterate (``<= 0``: feasible)."""

    phase: str
    iteration: int
    trainable: Design
    opt_state: optax.OptState
    best_trainable: Design
    best_value: float
    history: list[dict]
    schedule_iterations: int
    adam_iterations: int
    multipliers: np.ndarray
    penalty: float
    best_violation: float = math.inf
    update_violation: float = math.inf


@dataclasses.dataclass(frozen=True)
class OptimizationResult:
    """The best design found and the per-iteration history (iteration, phase,
    objective, max_violation, grad_norm, time_s), with the final multipliers [C] and
    penalty of the augmented Lagrangian (empty without constraints) and the best
    design's worst residual (``max_violation``, ``<= 0`` when feasible)."""

    design: Design
    history: list[dict]
    iterations: int
    objective_initial: float
    objective_final: float
    stop_reason: str
    multipliers: np.ndarray
    penalty: float
    max_violation: float


def _converged(history: list[dict], phase: str, settings: OptimizerSettings) -> bool:
    values = [row["objective"] for row in history if row["phase"] == phase]
    if len(values) <= settings.patience or history[-1]["max_violation"] > 0:
        return False
    old, new = values[-1 - settings.patience], values[-1]
    return abs(old - new) <= settings.tolerance * abs(new)


def _initial_state(design, spec, settings: OptimizerSettings, num_constraints: int) -> LoopState:
    trainable, _ = eqx.partition(design, spec)
    phase = "adam" if settings.adam_iterations > 0 else "lbfgs"
    opt_state = settings.optimizer(phase).init(trainable)
    return LoopState(
        phase,
        0,
        trainable,
        opt_state,
        trainable,
        math.inf,
        [],
        settings.adam_iterations,
        settings.adam_iterations,
        np.zeros(num_constraints),
        settings.constraint_penalty,
        math.inf,
    )


def _is_better(value: float, violation: float, best_value: float, best_violation: float) -> bool:
    """Feasible beats infeasible; among feasible the lower objective, among infeasible
    the smaller worst violation."""
    if violation <= 0:
        return best_violation > 0 or value < best_value
    return best_violation > 0 and violation < best_violation


def _check_extension(state: LoopState, settings: OptimizerSettings, checkpoint: Path) -> LoopState:
    """A resumed state may run more iterations than it was saved with, never fewer, and
    cannot go back to Adam once it has moved on to L-BFGS."""
    if state.phase == "lbfgs" and settings.adam_iterations != state.adam_iterations:
        raise InputError(
            f"checkpoint {checkpoint} has finished its Adam phase ({state.adam_iterations} iterations) and is in "
            f"L-BFGS, so adam_iterations = {settings.adam_iterations} cannot change it; extend lbfgs_iterations "
            "instead, or use --no-resume"
        )
    wanted = settings.iterations(state.phase)
    if state.iteration > wanted:
        key = "adam_iterations (--iterations)" if state.phase == "adam" else "lbfgs_iterations"
        raise InputError(
            f"checkpoint {checkpoint} is at {state.phase} iteration {state.iteration}, past {key} = {wanted}; "
            f"ask for at least {state.iteration}, or use --no-resume to start afresh"
        )
    return dataclasses.replace(state, adam_iterations=settings.adam_iterations)


def _next_phase(state: LoopState, settings: OptimizerSettings) -> LoopState | None:
    if state.phase == "lbfgs" or settings.lbfgs_iterations == 0:
        return None
    # L-BFGS starts from the best Adam point, not Adam's last (possibly noisy) iterate.
    opt_state = settings.optimizer("lbfgs").init(state.best_trainable)
    return dataclasses.replace(state, phase="lbfgs", iteration=0, trainable=state.best_trainable, opt_state=opt_state)


def _restarted_moments(opt_state: optax.OptState) -> optax.OptState:
    """``opt_state`` with Adam's moment estimates (and their bias-correction count)
    reset, its injected learning rate kept."""

    def restart(node):
        if isinstance(node, optax.ScaleByAdamState):
            zeros = jax.tree.map(jnp.zeros_like, node.mu)
            return optax.ScaleByAdamState(jnp.zeros_like(node.count), zeros, jax.tree.map(jnp.zeros_like, node.nu))
        return node

    return jax.tree.map(restart, opt_state, is_leaf=lambda node: isinstance(node, optax.ScaleByAdamState))


def _with_updated_multipliers(
    state: LoopState, residuals: np.ndarray, violation: float, settings: OptimizerSettings
) -> LoopState:
    """The outer step of the augmented Lagrangian (module docstring). Each outer step
    starts a new inner problem, so Adam's moments restart with it: moments carried over
    from a steeper penalty (a start far from feasible) would keep the steps small for
    hundreds of iterations, as the second moment forgets slowly. ``violation`` is the
    largest of ``residuals``."""
    penalty = state.penalty
    if violation > 0 and violation > 0.25 * state.update_violation:
        penalty = min(penalty * settings.penalty_growth, settings.max_penalty)
    return dataclasses.replace(
        state,
        multipliers=np.asarray(updated_multipliers(residuals, state.multipliers, state.penalty)),
        penalty=penalty,
        update_violation=max(violation, 0.0),
        opt_state=_restarted_moments(state.opt_state),
    )


def _iterate(state, frozen, objective, constraints, batch, optimizer, settings: OptimizerSettings, start) -> LoopState:
    """One optimisation step, returned as a new state: one assignment by the caller
    commits the iteration, so a Ctrl-C finds the state before it or after it, never
    half of it, and saves that."""
    opt_state = state.opt_state
    if state.phase == "adam":
        rate = settings.learning_rate_at(state.iteration, state.schedule_iterations)
        opt_state = _with_learning_rate(opt_state, rate)
    step = _step(
        state.trainable,
        opt_state,
        frozen,
        objective,
        constraints,
        *merit_inputs(state.multipliers, state.penalty),
        batch,
        optimizer,
    )
    value, grad_norm = float(step.objective), float(step.grad_norm)
    residuals = np.asarray(step.residuals)
    violation = float(np.max(residuals, initial=-math.inf))
    if not (math.isfinite(value) and math.isfinite(grad_norm) and np.all(np.isfinite(residuals))):
        raise FloatingPointError(
            f"objective became {value} (|grad| {grad_norm}) at {state.phase} iteration {state.iteration}; "
            "lower [optimizer] learning_rate"
        )
    constrained = not constraints.is_empty
    row = {
        "iteration": len(state.history),
        "phase": state.phase,
        "objective": value,
        "max_violation": violation if constrained else 0.0,
        "grad_norm": grad_norm,
        "time_s": time.perf_counter() - start,
    }
    best = (state.best_value, state.best_violation, state.best_trainable)
    if _is_better(value, violation, state.best_value, state.best_violation):
        best = (value, violation, state.trainable)
    new = dataclasses.replace(
        state,
        iteration=state.iteration + 1,
        trainable=step.trainable,
        opt_state=step.opt_state,
        best_value=best[0],
        best_violation=best[1],
        best_trainable=best[2],
        history=[*state.history, row],
    )
    if constrained and new.phase == "adam" and new.iteration % settings.multiplier_every == 0:
        new = _with_updated_multipliers(new, residuals, violation, settings)
    return new


def _report(state: LoopState, constrained: bool, settings: OptimizerSettings, progress) -> None:
    """The progress line of the iteration ``state`` has just committed."""
    row = state.history[-1]
    if state.iteration % settings.log_every == 0 or state.iteration == 1:
        progress(
            f"{state.phase} iter {row['iteration']:4d}  objective {row['objective']:.6g}  "
            + (f"violation {max(row['max_violation'], 0.0):.2e}  " if constrained else "")
            + f"|grad| {row['grad_norm']:.3e}  time {row['time_s']:.1f} s"
        )


def optimize(
    design: Design,
    spec: Design,
    objective: DesignObjective,
    batch: AbstractImpactBatch,
    settings: OptimizerSettings,
    checkpoint: Path | None = None,
    fingerprint: str = "",
    progress: Callable[[str], None] = lambda line: None,
    constraints: DesignConstraints = DesignConstraints(),
) -> OptimizationResult:
    """Minimise ``objective`` over the leaves of ``design`` that ``spec`` marks True,
    subject to ``constraints``.

    With ``checkpoint`` the state is saved every ``checkpoint_every`` iterations and
    at the end; an existing checkpoint with the same ``fingerprint`` is resumed, and
    extended if ``settings`` asks for more iterations than it has run (see the module
    docstring for the learning-rate schedule of the extra ones). The fingerprint should
    leave out the iteration counts (:meth:`helmetopt.optimize.settings.StudySettings.fingerprint`).
    Ctrl-C saves the checkpoint of the last completed iteration and raises
    :class:`~helmetopt.optimize.checkpoint.OptimizationInterrupted`.
    """
    _, frozen = eqx.partition(design, spec)
    count = constraints.count(batch.num_tests, design.num_regions, design.num_locations)
    state = _initial_state(design, spec, settings, count)
    if checkpoint is not None and checkpoint.exists():
        state = _check_extension(
            load_checkpoint(checkpoint, state, settings.optimizer, fingerprint), settings, checkpoint
        )
        extra = settings.iterations(state.phase) - state.iteration
        progress(
            f"resumed from {checkpoint} at {state.phase} iteration {state.iteration}"
            + (f"; {extra} more to run" if extra else "")
        )
    start = time.perf_counter() - (state.history[-1]["time_s"] if state.history else 0.0)
    stop_reason = "iterations"
    constrained = not constraints.is_empty
    final_state = state
    try:
        while state is not None:
            optimizer = settings.optimizer(state.phase)
            iterations = settings.iterations(state.phase)
            while state.iteration < iterations and not _converged(state.history, state.phase, settings):
                _interrupt.check()  # a Ctrl-C that an XLA callback swallowed stops here
                state = _iterate(state, frozen, objective, constraints, batch, optimizer, settings, start)
                _report(state, constrained, settings, progress)
                if checkpoint is not None and state.iteration % settings.checkpoint_every == 0:
                    save_checkpoint(checkpoint, state, fingerprint)
            stop_reason = "tolerance" if _converged(state.history, state.phase, settings) else "iterations"
            final_state = state
            state = _next_phase(state, settings)
    except KeyboardInterrupt:
        interrupted = final_state if state is None else state
        if checkpoint is not None:
            save_checkpoint(checkpoint, interrupted, fingerprint)
        raise OptimizationInterrupted(len(interrupted.history), checkpoint) from None
    if checkpoint is not None:
        save_checkpoint(checkpoint, final_state, fingerprint)
    history = final_state.history
    best = eqx.combine(final_state.best_trainable, frozen)
    return OptimizationResult(
        design=best,
        history=history,
        iterations=len(history),
        objective_initial=history[0]["objective"] if history else math.nan,
        objective_final=final_state.best_value,
        stop_reason=stop_reason,
        multipliers=np.asarray(final_state.multipliers),
        penalty=float(final_state.penalty),
        max_violation=float(final_state.best_violation) if constrained else 0.0,
    )


def objective_gradient(design: Design, spec: Design, objective, batch) -> Design:
    """Gradient of the objective with respect to the trainable leaves (None elsewhere),
    from the optimisation step's compiled evaluation without constraints."""
    trainable, frozen = eqx.partition(design, spec)
    constraints = DesignConstraints()
    multipliers, penalty = merit_inputs(np.zeros(0), 1.0)
    return evaluate_merit(trainable, frozen, objective, constraints, multipliers, penalty, batch).grad
