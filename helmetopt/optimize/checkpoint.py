"""Checkpoint files of the optimisation loop: one ``.npz`` with every array leaf of the
loop state (with the augmented Lagrangian's multipliers) and a JSON header (phase,
iteration, history, config fingerprint, Adam's schedule horizon, the
``adam_iterations`` the run was asked for, the penalty and the violations the loop
tracks).

A checkpoint that cannot be read, or that belongs to another configuration, raises
:class:`~helmetopt._validate.InputError`: it is never silently ignored or overwritten.
"""

import dataclasses
import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._atomic import atomic_open
from .._errors import OptimizationInterrupted  # noqa: F401  (raised by the loop)
from .._validate import InputError

FORMAT_VERSION = 4
PHASES = ("adam", "lbfgs")
"""The optimisation loop's phases, in order."""


def _arrays(state) -> tuple:
    return (state.trainable, state.opt_state, state.best_trainable, np.asarray(state.multipliers))


def save_checkpoint(path: Path, state, fingerprint: str) -> None:
    """Write ``state`` atomically (temporary file, then rename) so that an interrupted
    write never leaves a truncated checkpoint behind."""
    leaves = jax.tree.leaves(_arrays(state))
    header = {
        "format_version": FORMAT_VERSION,
        "fingerprint": fingerprint,
        "phase": state.phase,
        "iteration": state.iteration,
        "best_value": state.best_value,
        "history": state.history,
        "schedule_iterations": state.schedule_iterations,
        "adam_iterations": state.adam_iterations,
        "penalty": state.penalty,
        "best_violation": state.best_violation,
        "update_violation": state.update_violation,
    }
    with atomic_open(path, "wb") as handle:
        np.savez(
            handle, header=np.asarray(json.dumps(header)), **{f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}
        )


def load_checkpoint(path: Path, template, optimizer: Callable[[str], optax.GradientTransformation], fingerprint: str):
    """The loop state saved in ``path``, shaped like ``template`` (a fresh state of the
    same configuration; its phase's optimiser state is rebuilt, with ``optimizer(phase)``,
    when they differ)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            stored = [np.asarray(data[f"leaf_{i}"]) for i in range(len(data.files) - 1)]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as error:
        raise _corrupt(path, type(error).__name__) from None
    if not isinstance(header, dict):
        raise _corrupt(path, "its header is not a JSON object")
    if header.get("format_version") != FORMAT_VERSION:
        raise InputError(
            f"checkpoint {path} has format {header.get('format_version')}, not {FORMAT_VERSION} "
            "(written by another helmetopt version); delete it or use --no-resume"
        )
    if header.get("fingerprint") != fingerprint:
        raise InputError(f"checkpoint {path} belongs to another configuration; delete it or use another --out")
    _check_header(path, header)
    if header["phase"] != template.phase:
        opt_state = optimizer(header["phase"]).init(template.trainable)
        template = dataclasses.replace(template, phase=header["phase"], opt_state=opt_state)
    leaves, treedef = jax.tree.flatten(_arrays(template))
    if len(leaves) != len(stored) or any(np.shape(a) != b.shape for a, b in zip(leaves, stored)):
        raise InputError(f"checkpoint {path} is corrupt (its arrays do not match the design); delete it")
    trainable, opt_state, best, multipliers = jax.tree.unflatten(
        treedef, [jnp.asarray(b, dtype=jnp.asarray(a).dtype) for a, b in zip(leaves, stored)]
    )
    # The loop never saves a non-finite design (it stops first), so one is damage to
    # the file, not a learning rate to lower.
    if not all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves((trainable, best))):
        raise _corrupt(path, "NaN or infinite parameters")
    return dataclasses.replace(
        template,
        iteration=int(header["iteration"]),
        trainable=trainable,
        opt_state=opt_state,
        best_trainable=best,
        best_value=float(header["best_value"]),
        history=list(header["history"]),
        schedule_iterations=int(header["schedule_iterations"]),
        adam_iterations=int(header["adam_iterations"]),
        multipliers=np.asarray(multipliers),
        penalty=float(header["penalty"]),
        best_violation=float(header["best_violation"]),
        update_violation=float(header["update_violation"]),
    )


def _check_header(path: Path, header: dict) -> None:
    """Each header field has the type and range that :func:`save_checkpoint` writes."""

    def bad(key: str, expected: str):
        raise _corrupt(path, f"header {key} = {header.get(key)!r}, expected {expected}")

    def count(key: str) -> None:
        value = header.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            bad(key, "a whole number >= 0")

    if header.get("phase") not in PHASES:
        bad("phase", " or ".join(map(repr, PHASES)))
    for key in ("iteration", "schedule_iterations", "adam_iterations"):
        count(key)
    for key in ("best_value", "best_violation", "update_violation"):
        value = header.get(key)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or math.isnan(value):
            bad(key, "a number")
    penalty = header.get("penalty")
    if not isinstance(penalty, (int, float)) or isinstance(penalty, bool) or not 0 < penalty < math.inf:
        bad("penalty", "a finite number > 0")
    history = header.get("history")
    columns = {"iteration", "phase", "objective", "grad_norm", "time_s"}
    if not isinstance(history, list) or not all(isinstance(row, dict) and columns <= set(row) for row in history):
        bad("history", f"a list of rows with {', '.join(sorted(columns))}")


def _corrupt(path: Path, why: str) -> InputError:
    return InputError(f"checkpoint {path} is corrupt ({why}); delete it or use --no-resume")
