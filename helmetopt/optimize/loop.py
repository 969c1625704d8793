"""The optimisation loop: Adam with a warmup-cosine schedule, then optionally L-BFGS.

One ``eqx.filter_jit`` step per phase does value, gradient and update; only the
trainable half of :func:`equinox.partition` is differentiated (docs/model.md section 9).
The step is traced once per phase and reused (``step_trace_count`` reports its compiled
specialisations).
Runs are deterministic: no randomness anywhere, so a resumed run repeats an
uninterrupted one step for step.

A checkpoint may be resumed with more iterations than the run that wrote it (an
extended run): it continues from the saved state and runs the extra ones. Adam's
learning-rate schedule belongs to the run that started the checkpoint (its
``adam_iterations`` is saved as ``schedule_iterations``), so extra Adam iterations past
that horizon run at the schedule's final rate (``final_learning_fraction`` of the peak)
instead of restarting the cosine; to restart it, start a new run from the design
(``helmetopt optimize --init design.json``).
"""

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import optax

from .._validate import InputError
from .batches import AbstractImpactBatch
from .checkpoint import PHASES, OptimizationInterrupted, load_checkpoint, save_checkpoint  # noqa: F401
from .objectives import DesignObjective
from .parameters import DamperDesign


@dataclasses.dataclass(frozen=True)
class OptimizerSettings:
    """Optimiser options (every one is a config key under ``[optimizer]``).

    ``learning_rate`` is Adam's peak rate on the raw parameters, reached after
    ``warmup_iterations`` and decayed by a cosine to ``final_learning_fraction`` of it.
    A phase stops early once the objective changed by less than ``tolerance``
    (relative) over the last ``patience`` iterations.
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

    @functools.cache
    def optimizer(self, phase: str) -> optax.GradientTransformationExtraArgs:
        """The phase's Optax transformation; cached, so that equal settings give the same
        object and the jitted step (which holds it as static) is not traced again."""
        if phase == "lbfgs":
            return optax.lbfgs()
        schedule = optax.warmup_cosine_decay_schedule(
            init_value=self.learning_rate * self.final_learning_fraction,
            peak_value=self.learning_rate,
            warmup_steps=max(self.warmup_iterations, 1),
            decay_steps=max(self.adam_iterations, self.warmup_iterations + 1),
            end_value=self.learning_rate * self.final_learning_fraction,
        )
        return optax.chain(optax.adam(schedule))

    def iterations(self, phase: str) -> int:
        return self.adam_iterations if phase == "adam" else self.lbfgs_iterations

    def scheduled_optimizer(self, phase: str, schedule_iterations: int) -> optax.GradientTransformationExtraArgs:
        """:meth:`optimizer` with Adam's schedule decaying over ``schedule_iterations``
        (the horizon of the run that started, which an extended run keeps)."""
        return dataclasses.replace(self, adam_iterations=schedule_iterations).optimizer(phase)


def step_trace_count() -> int:
    """How many specialisations of the optimisation step this process holds compiled:
    the size of the step's jit cache, one entry per distinct (shapes, static settings)
    that traced it; equal settings and shapes reuse an entry. Read from JAX's cache
    (``jax.clear_caches`` empties it), so the module keeps no counter of its own."""
    return _step._cached._cache_size()


def _loss(trainable, frozen, objective, batch):
    return objective(eqx.combine(trainable, frozen), batch)


@eqx.filter_jit
def _step(trainable, opt_state, frozen, objective, batch, optimizer):
    """Objective and gradient norm at ``trainable``, and the updated parameters."""
    value, grad = eqx.filter_value_and_grad(_loss)(trainable, frozen, objective, batch)
    updates, opt_state = optimizer.update(
        grad,
        opt_state,
        trainable,
        value=value,
        grad=grad,
        value_fn=lambda p: _loss(p, frozen, objective, batch),
    )
    return eqx.apply_updates(trainable, updates), opt_state, value, optax.tree.norm(grad)


@dataclasses.dataclass
class LoopState:
    """Everything a resumed run needs: where it is, the parameters, optimiser state,
    Adam's schedule horizon (``schedule_iterations``) and the ``adam_iterations`` the
    run was asked for when the state was saved."""

    phase: str
    iteration: int
    trainable: DamperDesign
    opt_state: optax.OptState
    best_trainable: DamperDesign
    best_value: float
    history: list[dict]
    schedule_iterations: int
    adam_iterations: int


@dataclasses.dataclass(frozen=True)
class OptimizationResult:
    """The best design found and the per-iteration history (iteration, phase,
    objective, grad_norm, time_s)."""

    design: DamperDesign
    history: list[dict]
    iterations: int
    objective_initial: float
    objective_final: float
    stop_reason: str


def _converged(history: list[dict], phase: str, settings: OptimizerSettings) -> bool:
    values = [row["objective"] for row in history if row["phase"] == phase]
    if len(values) <= settings.patience:
        return False
    old, new = values[-1 - settings.patience], values[-1]
    return abs(old - new) <= settings.tolerance * abs(new)


def _initial_state(design, spec, settings) -> LoopState:
    trainable, _ = eqx.partition(design, spec)
    phase = "adam" if settings.adam_iterations > 0 else "lbfgs"
    opt_state = settings.optimizer(phase).init(trainable)
    return LoopState(
        phase, 0, trainable, opt_state, trainable, float("inf"), [], settings.adam_iterations, settings.adam_iterations
    )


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


def optimize(
    design: DamperDesign,
    spec: DamperDesign,
    objective: DesignObjective,
    batch: AbstractImpactBatch,
    settings: OptimizerSettings,
    checkpoint: Path | None = None,
    fingerprint: str = "",
    progress: Callable[[str], None] = lambda line: None,
) -> OptimizationResult:
    """Minimise ``objective`` over the leaves of ``design`` that ``spec`` marks True.

    With ``checkpoint`` the state is saved every ``checkpoint_every`` iterations and
    at the end; an existing checkpoint with the same ``fingerprint`` is resumed, and
    extended if ``settings`` asks for more iterations than it has run (see the module
    docstring for the learning-rate schedule of the extra ones). The fingerprint should
    leave out the iteration counts (:meth:`helmetopt.io.config.Config.fingerprint`).
    Ctrl-C saves the checkpoint of the last completed iteration and raises
    :class:`~helmetopt.optimize.checkpoint.OptimizationInterrupted`.
    """
    _, frozen = eqx.partition(design, spec)
    state = _initial_state(design, spec, settings)
    if checkpoint is not None and checkpoint.exists():
        state = _check_extension(load_checkpoint(checkpoint, state, settings, fingerprint), settings, checkpoint)
        extra = settings.iterations(state.phase) - state.iteration
        progress(
            f"resumed from {checkpoint} at {state.phase} iteration {state.iteration}"
            + (f"; {extra} more to run" if extra else "")
        )
    start = time.perf_counter() - (state.history[-1]["time_s"] if state.history else 0.0)
    stop_reason = "iterations"
    final_state = state
    try:
        while state is not None:
            optimizer = settings.scheduled_optimizer(state.phase, state.schedule_iterations)
            iterations = settings.iterations(state.phase)
            while state.iteration < iterations and not _converged(state.history, state.phase, settings):
                trainable, opt_state, value, grad_norm = _step(
                    state.trainable, state.opt_state, frozen, objective, batch, optimizer
                )
                value, grad_norm = float(value), float(grad_norm)
                if not math.isfinite(value):
                    raise FloatingPointError(
                        f"objective became {value} at {state.phase} iteration {state.iteration}; "
                        "lower [optimizer] learning_rate"
                    )
                row = {
                    "iteration": len(state.history),
                    "phase": state.phase,
                    "objective": value,
                    "grad_norm": grad_norm,
                    "time_s": time.perf_counter() - start,
                }
                improved = value < state.best_value
                best = (value, state.trainable) if improved else (state.best_value, state.best_trainable)
                # One assignment commits the iteration: a Ctrl-C finds the state before it
                # or after it, never half of it, and saves that.
                state = dataclasses.replace(
                    state,
                    iteration=state.iteration + 1,
                    trainable=trainable,
                    opt_state=opt_state,
                    best_value=best[0],
                    best_trainable=best[1],
                    history=[*state.history, row],
                )
                if state.iteration % settings.log_every == 0 or state.iteration == 1:
                    progress(
                        f"{state.phase} iter {row['iteration']:4d}  objective {value:.6g}  "
                        f"|grad| {grad_norm:.3e}  time {row['time_s']:.1f} s"
                    )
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
        objective_initial=history[0]["objective"] if history else float("nan"),
        objective_final=final_state.best_value,
        stop_reason=stop_reason,
    )


def objective_gradient(design: DamperDesign, spec: DamperDesign, objective, batch) -> DamperDesign:
    """Gradient of the objective with respect to the trainable leaves (None elsewhere)."""
    trainable, frozen = eqx.partition(design, spec)
    return eqx.filter_jit(eqx.filter_grad(_loss))(trainable, frozen, objective, batch)
