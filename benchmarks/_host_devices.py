"""One XLA CPU device per core (or ``--host-devices N``), set before JAX starts.

XLA's CPU client is one device by default, and a batched fixed-step scan runs on one
thread of it; with one device per core, :func:`helmetopt.parallel.map_batch` gives
each core its share of the batch. Import this module before anything imports JAX.
"""

import os
import sys

if "jax" in sys.modules:
    raise RuntimeError("import _host_devices before anything imports jax")


def _requested_devices() -> int:
    if "--host-devices" in sys.argv:
        position = sys.argv.index("--host-devices")
        count = int(sys.argv[position + 1])
        del sys.argv[position : position + 2]
        return count
    return os.cpu_count() or 1


HOST_DEVICES = _requested_devices()
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={HOST_DEVICES}".strip()
