"""N local processes of one command under ``jax.distributed``, watched until they end.

Each process runs ``python -m helmetopt <arguments>`` with the coordinator on
127.0.0.1 (a free port, bound to the loopback only), its index in ``JAX_PROCESS_ID``
and one CPU device. Process 0's stdout is the run's; its progress lines are relayed.
When a process fails, the others are stopped at once (they would otherwise wait in a
collective for the one that is gone) and its error becomes the run's one line.

No JAX here: the launcher only starts and watches processes.
"""

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ._common import fail

POLL_S = 0.1
"""How often the launcher looks at its processes [s]."""
FINISH_GRACE_S = 60.0
"""How long the other processes may run on after process 0 has written the result [s]
(each only shuts down its connection to the coordinator)."""
_DEVICE_COUNT_FLAG = re.compile(r"--xla_force_host_platform_device_count=\S*")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def process_environment(index: int, count: int, port: int) -> dict:
    """The environment of local process ``index`` of ``count``: the variables
    :func:`helmetopt.parallel.initialize_distributed` reads, the CPU platform (unless
    ``JAX_PLATFORMS`` is set) with one device, and this helmetopt on the import path."""
    env = dict(os.environ)
    address = f"127.0.0.1:{port}"
    env.update(
        JAX_COORDINATOR_ADDRESS=address,
        JAX_COORDINATOR_BIND_ADDRESS=address,  # jax binds every interface by default
        JAX_NUM_PROCESSES=str(count),
        JAX_PROCESS_ID=str(index),
    )
    env.setdefault("JAX_PLATFORMS", "cpu")
    flags = _DEVICE_COUNT_FLAG.sub("", env.get("XLA_FLAGS", "")).strip()
    env["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count=1".strip()
    package_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(part for part in (package_root, env.get("PYTHONPATH")) if part)
    return env


def _error_line(stderr_text: str) -> str:
    """A failed process's own one-line error, else the last line it wrote."""
    lines = [line.strip() for line in re.split(r"[\r\n]", stderr_text) if line.strip()]
    for line in lines:
        if line.startswith("helmetopt: error: "):
            return line.removeprefix("helmetopt: error: ")
    return lines[-1] if lines else "no message"


class _ProgressRelay:
    """Process 0's progress lines (``sweep: ...``), copied to this stderr as they come;
    anything else it writes is kept back (the run's error is reported on its own)."""

    def __init__(self, path: Path):
        self._path, self._read, self._pending = path, 0, ""

    def pump(self) -> None:
        with open(self._path, encoding="utf-8", errors="replace") as stream:
            stream.seek(self._read)
            text = stream.read()
            self._read = stream.tell()
        *complete, self._pending = re.split(r"([\r\n])", self._pending + text) if text else [self._pending]
        for piece, end in zip(complete[0::2], complete[1::2]):
            if piece.startswith("sweep:"):
                sys.stderr.write(("\r" + piece) if end == "\r" else piece + "\n")
        sys.stderr.flush()


def _stop(processes: list[subprocess.Popen]) -> None:
    for process in processes:
        if process.poll() is None:
            process.kill()
    for process in processes:
        process.wait()


def _exit_code(returncode: int) -> int:
    return returncode if returncode > 0 else 128 + (-returncode or signal.SIGABRT)


def run_local_processes(arguments: list[str], count: int) -> int:
    """Run ``helmetopt <arguments>`` as ``count`` processes of one distributed run and
    return 0 once all have succeeded, after printing process 0's stdout. A failed
    process stops the others; its error becomes one line and the exit code."""
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="helmetopt-processes-") as folder:
        logs = [Path(folder) / f"process{index}.stderr" for index in range(count)]
        stdout_path = Path(folder) / "process0.stdout"
        processes = []
        try:
            for index in range(count):
                words = arguments if index == 0 else [*arguments, "--quiet"]
                with open(logs[index], "wb") as stderr, open(stdout_path if index == 0 else os.devnull, "wb") as stdout:
                    processes.append(
                        subprocess.Popen(
                            [sys.executable, "-m", "helmetopt", *words],
                            env=process_environment(index, count, port),
                            stdin=subprocess.DEVNULL,
                            stdout=stdout,
                            stderr=stderr,
                        )
                    )
            relay, finished_at = _ProgressRelay(logs[0]), None
            while True:
                relay.pump()
                codes = [process.poll() for process in processes]
                failed = [index for index, code in enumerate(codes) if code not in (None, 0)]
                if failed:
                    _stop(processes)
                    texts = {index: logs[index].read_text(errors="replace") for index in failed}
                    own = [index for index in failed if "helmetopt: error: " in texts[index]]
                    index = (own or failed)[0]
                    fail(f"process {index} of {count}: {_error_line(texts[index])}", _exit_code(codes[index]))
                if all(code == 0 for code in codes):
                    break
                if codes[0] == 0:
                    finished_at = finished_at or time.monotonic()
                    if time.monotonic() - finished_at > FINISH_GRACE_S:
                        _stop(processes)
                        late = [index for index, code in enumerate(codes) if code is None]
                        fail(f"processes {late} had not ended {FINISH_GRACE_S:.0f} s after process 0 wrote the result")
                time.sleep(POLL_S)
        except BaseException:
            _stop(processes)
            raise
        sys.stdout.write(stdout_path.read_text())
    return 0
