"""``--host-devices N``: N emulated XLA CPU devices, set before JAX starts (default 1).

With several, :func:`helmetopt.parallel.map_batch` splits each batch over them, one
share per device (``benchmarks/RESULTS.md`` records what that did on a 2-core CPU).
Import this module before anything imports JAX.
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
    return 1


HOST_DEVICES = _requested_devices()
os.environ["XLA_FLAGS"] = (
    f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={HOST_DEVICES}".strip()
)
