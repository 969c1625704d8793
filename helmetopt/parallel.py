"""Spreading a batch of impacts over every device JAX can see.

Single host: all local devices (GPUs, or CPU devices made with
``XLA_FLAGS=--xla_force_host_platform_device_count=N``) form a one-axis mesh, and
:func:`map_batch` splits the leading (test) axis of a batch over it with a
``NamedSharding``; inside ``jit`` the SPMD partitioner runs each device's share, in
cache-sized chunks.
Multi-host: call :func:`initialize_distributed` first in every process (it wraps
``jax.distributed.initialize``, which reads the cluster's environment on SLURM, or
takes the coordinator address explicitly); ``jax.devices()`` is then global, and the
Monte Carlo sweep gives each process its own share of the chunks and merges the
streaming statistics with ``process_allgather``.
"""

from collections.abc import Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import PyTree

BATCH_AXIS = "batch"


def batch_sharding() -> NamedSharding | None:
    """Sharding of a leading batch axis over all devices; ``None`` with one device."""
    devices = jax.devices()
    if len(devices) == 1:
        return None
    return NamedSharding(Mesh(np.asarray(devices), (BATCH_AXIS,)), PartitionSpec(BATCH_AXIS))


def map_batch(function: Callable[[PyTree], PyTree], inputs: PyTree, chunk_size: int) -> PyTree:
    """``jax.vmap(function)(inputs)``, computed ``chunk_size`` items at a time on every
    device, with the leading axis split over all devices.

    Chunks keep a fixed-step solver's working set in cache: every step touches each
    state array of the batch dozens of times, and a 10,000-wide batch runs those passes
    from L2/L3 instead of L1. Too small a chunk pays each step's kernel launches for
    few items instead. The best size depends on the model: chunks of 64 for the
    impactor, whose per-impact matrices are large, and 1024 for the drop, whose matrices
    are shared (``MATRIX_CHUNK``, ``DROP_CHUNK``; benchmarks/RESULTS.md).
    With several devices (and a batch that divides evenly) the batch is reshaped to
    [devices, share] with the first axis sharded, so the SPMD partitioner gives each
    device its own share to chunk through. Differentiable (the chunks are a scan).
    """
    size = jax.tree.leaves(inputs)[0].shape[0]
    sharding = batch_sharding()
    devices = 1 if sharding is None or size % len(sharding.mesh.devices) != 0 else len(sharding.mesh.devices)
    share = size // devices

    def chunked(tree):
        if share <= chunk_size:
            return jax.vmap(function)(tree)
        return jax.lax.map(function, tree, batch_size=chunk_size)

    if devices == 1:
        return chunked(inputs)
    split = jax.tree.map(
        lambda leaf: jax.lax.with_sharding_constraint(leaf.reshape(devices, share, *leaf.shape[1:]), sharding), inputs
    )
    return jax.tree.map(lambda leaf: leaf.reshape(size, *leaf.shape[2:]), jax.vmap(chunked)(split))


def initialize_distributed(**kwargs) -> None:
    """``jax.distributed.initialize(**kwargs)`` for multi-host runs (call once per
    process, before anything else touches JAX devices)."""
    jax.distributed.initialize(**kwargs)


def is_primary_process() -> bool:
    """Whether this is process 0 of a multi-host run (or the only process): the one that
    writes the run's files, so that processes sharing a folder do not race on them."""
    return jax.process_index() == 0
