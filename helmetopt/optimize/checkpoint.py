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
import os
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import InputError

FORMAT_VERSION = 3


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
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "wb") as handle:
        np.savez(
            handle, header=np.asarray(json.dumps(header)), **{f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)}
        )
    os.replace(temporary, path)


def load_checkpoint(path: Path, template, settings, fingerprint: str):
    """The loop state saved in ``path``, shaped like ``template`` (a fresh state of the
    same configuration; its phase's optimiser state is rebuilt when they differ)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            stored = [np.asarray(data[f"leaf_{i}"]) for i in range(len(data.files) - 1)]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as error:
        raise InputError(f"checkpoint {path} is corrupt ({type(error).__name__}); delete it to start afresh") from None
    if header.get("format_version") != FORMAT_VERSION:
        raise InputError(
            f"checkpoint {path} has format {header.get('format_version')}, not {FORMAT_VERSION} "
            "(written by another helmetopt version); delete it or use --no-resume"
        )
    if header.get("fingerprint") != fingerprint:
        raise InputError(f"checkpoint {path} belongs to another configuration; delete it or use another --out")
    if header["phase"] != template.phase:
        opt_state = settings.optimizer(header["phase"]).init(template.trainable)
        template = dataclasses.replace(template, phase=header["phase"], opt_state=opt_state)
    leaves, treedef = jax.tree.flatten(_arrays(template))
    if len(leaves) != len(stored) or any(np.shape(a) != b.shape for a, b in zip(leaves, stored)):
        raise InputError(f"checkpoint {path} is corrupt (its arrays do not match the design); delete it")
    trainable, opt_state, best, multipliers = jax.tree.unflatten(
        treedef, [jnp.asarray(b, dtype=jnp.asarray(a).dtype) for a, b in zip(leaves, stored)]
    )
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
