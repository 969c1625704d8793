"""Output folders and files: one run per folder (a real second process holds the lock),
stale locks taken over, atomic writes, and OS errors, Ctrl-C and a closed pipe as one
line and an exit code."""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import pytest

from helmetopt import InputError
from helmetopt._atomic import atomic_open, write_text_atomic
from helmetopt.cli import main
from helmetopt.cli._common import run_command
from helmetopt.cli._lock import LOCK_NAME, hold_output_folder
from helmetopt.optimize.checkpoint import OptimizationInterrupted

ROOT = Path(__file__).resolve().parent.parent

HOLDER = textwrap.dedent(
    """
    import sys
    from helmetopt.cli._lock import hold_output_folder
    with hold_output_folder(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.read()
    """
)


@pytest.fixture
def holder(tmp_path):
    """A second Python process that holds ``tmp_path / "out"`` until told to stop."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(tmp_path / "out")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert process.stdout.readline().strip() == "held"
    yield process
    if process.poll() is None:
        process.kill()
    process.wait()


def _one_line_error(capsys, call, code=2):
    with pytest.raises(SystemExit) as exit_:
        call()
    err = capsys.readouterr().err
    assert exit_.value.code == code, err
    assert err.startswith("helmetopt: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_a_folder_held_by_another_process_is_refused_and_a_killed_holder_is_taken_over(tmp_path, holder, capsys):
    out = tmp_path / "out"
    record = json.loads((out / LOCK_NAME).read_text())
    assert record["pid"] == holder.pid
    err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", str(out)]))
    assert f"{out} is in use by PID {holder.pid}" in err
    with pytest.raises(InputError, match=f"in use by PID {holder.pid}"):
        with hold_output_folder(out):
            pass
    # SIGKILL leaves the record behind but the kernel drops the lock: the next run takes over.
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert (out / LOCK_NAME).exists()
    with hold_output_folder(out) as folder:
        assert folder == out
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
    notice = capsys.readouterr().err
    assert notice.startswith(f"helmetopt: taking over {out}") and f"PID {holder.pid}" in notice
    assert not (out / LOCK_NAME).exists()  # released


def test_released_folder_is_free_and_an_unused_new_folder_is_removed(tmp_path):
    out = tmp_path / "new" / "deeper"
    with pytest.raises(InputError, match="boom"):
        with hold_output_folder(out):
            raise InputError("boom")
    assert not out.exists()  # created for a run that wrote nothing
    (tmp_path / "kept").mkdir()
    with hold_output_folder(tmp_path / "kept"):
        (tmp_path / "kept" / "a.txt").write_text("x")
    with hold_output_folder(tmp_path / "kept"):  # free again
        pass
    assert os.listdir(tmp_path / "kept") == ["a.txt"]


def test_output_folder_problems_are_one_line_errors_up_front(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", str(afile)]))
    assert f"--out {afile} exists and is not a folder" in err
    err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", os.devnull]))
    assert os.devnull in err
    err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", str(afile / "sub")]))
    assert str(afile / "sub") in err
    (tmp_path / "o" / "sweep_summary.json").mkdir(parents=True)
    err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", str(tmp_path / "o")]))
    assert str(tmp_path / "o" / "sweep_summary.json") in err and "is a folder" in err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_output_folder_is_a_one_line_error(tmp_path, capsys):
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        err = _one_line_error(capsys, lambda: main(["sweep", "--samples", "4", "--out", str(locked)]))
    finally:
        locked.chmod(0o700)
    assert f"cannot write in output folder {locked}" in err


def test_atomic_write_keeps_the_old_file_on_failure_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "design.json"
    write_text_atomic(path, "old\n")
    with pytest.raises(RuntimeError):
        with atomic_open(path) as handle:
            handle.write("half of the new")
            raise RuntimeError
    assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["design.json"]
    write_text_atomic(path, "new\n")
    assert path.read_text() == "new\n" and os.listdir(tmp_path) == ["design.json"]
    # Never renamed onto a folder or a device.
    (tmp_path / "folder").mkdir()
    with pytest.raises(IsADirectoryError):
        write_text_atomic(tmp_path / "folder", "x")
    with pytest.raises(OSError, match="not a regular file"):
        write_text_atomic(os.devnull, "x")
    assert sorted(os.listdir(tmp_path)) == ["design.json", "folder"]


def _command(run):
    """main's wrapper around a stand-in command whose body is ``run``."""
    return lambda: run_command(SimpleNamespace(run=run))


def test_os_errors_interrupts_and_broken_pipes_become_one_line_and_an_exit_code(tmp_path, capsys):
    def missing(args):
        open(tmp_path / "no" / "such.k", "w")

    err = _one_line_error(capsys, _command(missing))
    assert str(tmp_path / "no" / "such.k") in err and "No such file" in err

    def full(args):
        raise OSError(28, "No space left on device", str(tmp_path / "deck.k"))

    assert "deck.k: No space left on device" in _one_line_error(capsys, _command(full))

    def interrupted(args):
        raise OptimizationInterrupted(7, tmp_path / "checkpoint.npz")

    err = _one_line_error(capsys, _command(interrupted), code=130)
    assert err == (
        f"helmetopt: error: interrupted at iteration 7; checkpoint saved in {tmp_path / 'checkpoint.npz'}; "
        f"re-run the same command to resume from {tmp_path / 'checkpoint.npz'}\n"
    )

    def ctrl_c(args):
        raise KeyboardInterrupt

    assert "interrupted" in _one_line_error(capsys, _command(ctrl_c), code=130)

    def closed_pipe(args):
        raise BrokenPipeError(32, "Broken pipe")

    with pytest.raises(SystemExit) as exit_:
        _command(closed_pipe)()
    assert exit_.value.code == 141 and capsys.readouterr().err == ""


def _interrupted_optimize(capsys, out: Path, *flags) -> str:
    """The error line ``helmetopt optimize --out OUT`` ends with after a Ctrl-C (exit
    130), after its progress lines."""
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--out", str(out), *flags])
    err = capsys.readouterr().err
    assert exit_.value.code == 130 and "Traceback" not in err, err
    last = err.splitlines()[-1]
    assert last.startswith("helmetopt: error: interrupted "), err
    return last


def test_ctrl_c_in_every_phase_of_optimize_says_where_the_state_is_and_how_to_continue(tmp_path, capsys, monkeypatch):
    """Ctrl-C raised from each phase of ``optimize`` (building the problem, scoring the
    designs after the loop, writing the design, after it): the line names the
    checkpoint or the design file and the command that continues the run. (Iterating
    is the loop's own test: test_design_loop.py.)"""
    from helmetopt.cli import optimize as command
    from helmetopt.optimize import study

    def ctrl_c(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "out"
    checkpoint = out / "checkpoint.npz"
    monkeypatch.setattr(study, "build_problem", ctrl_c)
    err = _interrupted_optimize(capsys, out)
    assert "before the first iteration" in err and "re-run the same command to start" in err
    out.mkdir(exist_ok=True)
    checkpoint.write_bytes(b"an earlier run's")
    assert f"re-run the same command to resume from {checkpoint}" in _interrupted_optimize(capsys, out)
    checkpoint.unlink()

    problem = SimpleNamespace(design=None, spec=None, objective=None, batch=None, training_batch=None, constraints=None)
    monkeypatch.setattr(study, "build_problem", lambda config, start, region_names=None: problem)
    monkeypatch.setattr(study, "optimize", lambda *args: SimpleNamespace(iterations=12))
    monkeypatch.setattr(study, "_scored", ctrl_c)
    err = _interrupted_optimize(capsys, out)
    assert (
        f"scoring the designs after 12 iterations; re-run the same command to score them: it resumes from {checkpoint}"
        in err
    )
    err = _interrupted_optimize(capsys, out, "--no-resume")  # which would discard the checkpoint again
    assert f"re-run the same command without --no-resume to score them: it resumes from {checkpoint}" in err
    (tmp_path / "keep_none.toml").write_text("[output]\ncheckpoint = false\n")
    err = _interrupted_optimize(capsys, tmp_path / "b", "--config", str(tmp_path / "keep_none.toml"))
    assert "no checkpoint was kept ([output] checkpoint = false), so re-running the same command starts again" in err

    finished = SimpleNamespace(
        problem=SimpleNamespace(
            batch=SimpleNamespace(location_names=("drop",)), design_names=("drop",), closed_form=None
        ),
        result=SimpleNamespace(design=None, iterations=12, history=[]),
        summary={},
        feasible=True,
    )
    monkeypatch.setattr(command, "run_study", lambda *args: finished)
    monkeypatch.setattr(command, "study_record", lambda *args: {})
    written = []

    def write_design(path, *rest):
        if written:  # the design file is written; Ctrl-C comes during the next file
            raise KeyboardInterrupt
        if stop_writing:
            raise KeyboardInterrupt
        written.append(path)

    monkeypatch.setattr(command, "write_design", write_design)
    stop_writing = True
    err = _interrupted_optimize(capsys, out)
    assert f"writing the results to {out}" in err and "to write them: it resumes from" in err
    stop_writing = False
    err = _interrupted_optimize(capsys, out)
    design = out / "design.json"
    assert f"after writing the design to {design}" in err
    assert f"helmetopt evaluate --design {design}, or re-run the same command to redo them" in err


CLOSED_PIPE_WRITER = textwrap.dedent(
    """
    import sys
    from types import SimpleNamespace
    from helmetopt.cli._common import emit, run_command
    run = lambda args: emit({"values": list(range(10**5))}, True, None)
    sys.exit(run_command(SimpleNamespace(run=run)))
    """
)


def test_json_into_a_closed_pipe_exits_quietly():
    """``helmetopt ... --json | head -c 0``: exit 141, no traceback, no 'Exception ignored'."""
    read, write = os.pipe()
    os.close(read)  # the reader has gone before the first byte is written
    try:
        writer = subprocess.run(
            [sys.executable, "-c", CLOSED_PIPE_WRITER],
            stdout=write,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    finally:
        os.close(write)
    assert writer.returncode == 141 and writer.stderr == ""
