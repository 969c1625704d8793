"""Spreading a batch of impacts over every device JAX can see.

Single host: all local devices (GPUs, or CPU devices made with
``XLA_FLAGS=--xla_force_host_platform_device_count=N``) form a one-axis mesh, and the
leading (test) axis of a batch is split over it with a ``NamedSharding``; inside
``jit`` the SPMD partitioner then runs each device's share of the vmapped simulations.
Multi-host: call :func:`initialize_distributed` first in every process (it wraps
``jax.distributed.initialize``, which reads the cluster's environment on SLURM, or
takes the coordinator address explicitly); ``jax.devices()`` is then global, and the
Monte Carlo sweep gives each process its own share of the chunks and merges the
streaming statistics with ``process_allgather``.
"""

import equinox as eqx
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


def shard_batch(tree: PyTree, batch_size: int) -> PyTree:
    """Constrain every array leaf whose leading axis is ``batch_size`` to be split over
    the devices (a no-op on one device, or when the batch does not divide evenly).

    Works inside ``jit`` (a sharding constraint) and outside (a device placement).
    """
    sharding = batch_sharding()
    if sharding is None or batch_size % len(sharding.mesh.devices) != 0:
        return tree

    def place(leaf):
        if eqx.is_array(leaf) and leaf.ndim >= 1 and leaf.shape[0] == batch_size:
            return jax.lax.with_sharding_constraint(leaf, sharding)
        return leaf

    return jax.tree.map(place, tree)


def initialize_distributed(**kwargs) -> None:
    """``jax.distributed.initialize(**kwargs)`` for multi-host runs (call once per
    process, before anything else touches JAX devices)."""
    jax.distributed.initialize(**kwargs)
