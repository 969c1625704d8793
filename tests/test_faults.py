"""Results checked before they are reported, one run per output folder (``run.json``),
and faults: Ctrl-C that a callback swallows, temporary files a killed run left."""

import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate, optimize

from helmetopt._errors import InputError
from helmetopt.cli._common import EXIT_INFEASIBLE, hold_out, run_command
from helmetopt.cli._runs import PREVIOUS_FOLDER, RUN_FILE, check_design_file
from helmetopt.models.pads.base import BottomingContact
from helmetopt.optimize.batches import AbstractImpactBatch
from helmetopt.scenarios.result_checks import end_stop_reach_m, result_problems

ROOT = Path(__file__).resolve().parent.parent


# --- results checked before they are reported ----------------------------------------


@pytest.mark.parametrize("energy_J", [1.0, 111.23, 400.0])
def test_the_end_stop_reach_bounds_the_penetration_that_the_energy_reaches(energy_J):
    """All of ``energy_J`` spent on the end stop alone presses it in to the depth where
    its work equals the energy: the bound is above that depth, and by at most twice the
    onset width (the force lies between ``k (p - w)`` and ``k p``, so the depth is at least
    ``sqrt(2 E / k)`` and the bound at most ``2 w`` more)."""
    contact = BottomingContact()
    k, w = float(contact.stiffness_N_m), float(contact.onset_width_m)

    def work(p):
        return integrate.quad(lambda q: k * q**2 / (q + w), 0.0, p)[0]

    depth = optimize.brentq(lambda p: work(p) - energy_J, 0.0, 1.0, xtol=1e-15)
    reach = float(end_stop_reach_m(energy_J, contact))
    assert depth <= reach <= depth + 2 * w


def _drop_metrics(**changes):
    metrics = {
        "stroke_used_m": np.array([0.0399]),
        "hic15": np.array([350.0]),
        "solver_succeeded": np.array([True]),
        "initial_energy_J": np.array([111.23]),
        "pad_work_J": np.array([111.2]),
        "brain_dissipated_J": np.array([0.0]),
        "residual_energy_J": np.array([0.03]),
        "restitution": np.array([np.nan]),
        "newton_residual": np.array([1e-5]),
    }
    return metrics | {name: np.atleast_1d(value) for name, value in changes.items()}


@pytest.mark.parametrize(
    "changes, words",
    [
        ({}, None),
        ({"solver_succeeded": False}, "the ODE solver failed"),
        ({"hic15": np.inf}, "hic15 is not finite"),
        ({"stroke_used_m": 0.198}, "stroke used 0.198 m is past the pad's 0.04 m"),
        ({"pad_work_J": -4.2e10}, "the energies do not balance"),
        ({"newton_residual": 0.5}, "the solver's Newton iterations did not converge"),
    ],
)
def test_each_rule_refuses_its_absurd_result_and_passes_a_sound_one(changes, words):
    # A sound 7 m/s drop onto a 40 mm damper; the absurd values are the (atol 1e10).
    problems = result_problems(_drop_metrics(**changes), ["7 m/s"], 0.04, 111.23, may_be_nan=("restitution",))
    if words is None:
        assert problems == []
    else:
        assert len(problems) == 1 and problems[0].startswith("7 m/s: ") and words in problems[0], problems


def test_a_stroke_just_inside_the_end_stop_s_reach_passes():
    reach = float(end_stop_reach_m(111.23))
    inside = result_problems(
        _drop_metrics(stroke_used_m=0.04 + 0.99 * reach), ["a"], 0.04, 111.23, may_be_nan=("restitution",)
    )
    outside = result_problems(
        _drop_metrics(stroke_used_m=0.04 + 1.01 * reach), ["a"], 0.04, 111.23, may_be_nan=("restitution",)
    )
    assert inside == [] and len(outside) == 1


@pytest.mark.parametrize("name, value", [("atol", 1e10), ("atol", 1e-5), ("rtol", 1e300), ("rtol", 1e-16)])
def test_a_solver_with_tolerances_it_cannot_resolve_an_impact_with_is_refused(name, value):
    from helmetopt.solvers import Tsit5Solver

    with pytest.raises(InputError, match=re.escape(f"Tsit5Solver {name} = {value:g} is outside")):
        Tsit5Solver(**{name: value})


def test_optimize_with_atol_1e10_exits_2_before_simulating(tmp_path, capsys):
    from helmetopt.cli.main import main

    config = tmp_path / "c.toml"
    config.write_text('[scenario]\nkind = "drop"\natol = 1e10\n[objective]\nterms = {peak_force = 1.0}\n')
    with pytest.raises(SystemExit) as exit_:
        main(["optimize", "--config", str(config), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("helmetopt: error:")]
    assert exit_.value.code == 2 and len(errors) == 1 and "atol = 1e+10" in errors[0], err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


# --- an output folder holds one run ----------------------------------------------------


def _run(folder: Path, writes: dict, code: int = 0, outputs=("design.json", "design_infeasible.json", "history.csv")):
    """A command holding ``folder`` that writes ``writes`` (name -> text) and ends with
    exit ``code``; returns the exit code as the command line reports it."""

    def run(args):
        out = hold_out(folder, (*outputs, "checkpoint.npz"), kept=("checkpoint.npz",))
        for name, text in writes.items():
            (out / name).write_text(text)
        if code:
            raise SystemExit(code)
        return 0

    try:
        return run_command(SimpleNamespace(run=run))
    except SystemExit as stop:
        return stop.code


def test_an_infeasible_rerun_moves_the_feasible_result_aside_and_says_which_run_wrote_what(tmp_path, capsys):
    out = tmp_path / "out"
    assert _run(out, {"design.json": "feasible", "history.csv": "1", "checkpoint.npz": "state"}) == 0
    first = json.loads((out / RUN_FILE).read_text())
    assert first["status"] == "succeeded" and first["exit_code"] == 0
    assert first["files"] == ["design.json", "history.csv", "checkpoint.npz"]
    assert _run(out, {"design_infeasible.json": "least infeasible", "history.csv": "2"}, EXIT_INFEASIBLE) == 4
    second = json.loads((out / RUN_FILE).read_text())
    assert second["status"] == "infeasible" and second["exit_code"] == 4 and "ended" in second
    assert not (out / "design.json").exists()  # the feasible one is the previous run's
    assert (out / PREVIOUS_FOLDER / "design.json").read_text() == "feasible"
    assert (out / PREVIOUS_FOLDER / "history.csv").read_text() == "1"
    assert json.loads((out / PREVIOUS_FOLDER / RUN_FILE).read_text()) == first
    assert (out / "checkpoint.npz").read_text() == "state"  # what a resumed run reads stays

    capsys.readouterr()
    check_design_file(out / "design_infeasible.json")  # this run's file, from a run that did not succeed
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "ended infeasible (exit 4" in err
    check_design_file(out / PREVIOUS_FOLDER / "design.json")  # the previous run's own record: succeeded
    assert capsys.readouterr().err == ""
    (out / "design.json").write_text("copied back")
    with pytest.raises(InputError, match="was not written by the last run in its folder"):
        check_design_file(out / "design.json")


def test_a_run_refused_for_its_input_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "new"
    assert _run(out, {}, 2) == 2
    assert not out.exists()  # a folder of its own goes
    assert _run(out, {"design.json": "first", "checkpoint.npz": "state"}) == 0
    assert _run(out, {"design.json": "second"}) == 0
    before = {path.relative_to(out): path.read_text() for path in out.rglob("*") if path.is_file()}
    assert before[Path(PREVIOUS_FOLDER) / "design.json"] == "first"
    assert _run(out, {}, 2) == 2  # e.g. its checkpoint belongs to another configuration
    assert {path.relative_to(out): path.read_text() for path in out.rglob("*") if path.is_file()} == before


def test_stale_temporary_files_of_a_killed_run_are_removed_by_the_next_run(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    stale = [out / ".checkpoint.1a2b3c4d.tmp.npz", out / ".design.0badf00d.tmp.json"]
    for path in stale:
        path.write_bytes(b"half written")
    (out / "notes.txt").write_text("the user's")
    assert _run(out, {"design.json": "x"}) == 0
    assert not any(path.exists() for path in stale)
    assert (out / "notes.txt").read_text() == "the user's"
    assert "removed 2 temporary files a killed run left" in capsys.readouterr().err


def test_a_checkpoint_write_that_fails_leaves_no_temporary_file(tmp_path, monkeypatch):
    from helmetopt._atomic import atomic_open

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError), atomic_open(tmp_path / "checkpoint.npz", "wb") as handle:
        handle.write(b"12")
        full()
    assert list(tmp_path.iterdir()) == []


# --- Ctrl-C ----------------------------------------------------------------------------


def test_a_ctrl_c_that_a_callback_swallowed_still_ends_the_command_with_130(capsys):
    """A KeyboardInterrupt raised inside a callback that catches it (as XLA's do) is
    remembered by the handler, and the command ends as interrupted, not exit 0."""
    from helmetopt import _interrupt

    def run(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the handler runs here
        except KeyboardInterrupt:
            pass  # what a callback's wrapper does with it
        return 0

    previous = _interrupt.install()
    try:
        with pytest.raises(SystemExit) as exit_:
            run_command(SimpleNamespace(run=run))
    finally:
        _interrupt.restore(previous)
    assert exit_.value.code == 130 and "interrupted" in capsys.readouterr().err
    assert not _interrupt.pending()


def test_a_ctrl_c_that_python_swallows_in_a_finaliser_prints_nothing_and_stays_pending(monkeypatch):
    """SIGINT inside code that Python runs where it cannot raise (a gc callback such as
    jaxlib's, a ``__del__``): Python would print "Exception ignored" and a traceback. The
    handler's hook keeps quiet about the interrupt, which stays pending for the command's
    next check; any other unraisable error still reaches the hook that was in place."""
    from helmetopt import _interrupt

    reached = []
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: reached.append(type(unraisable.exc_value)))

    class InterruptedFinaliser:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # the handler raises here, inside __del__

    class FailingFinaliser:
        def __del__(self):
            raise ValueError("not an interrupt")

    previous = _interrupt.install()
    try:
        finaliser = InterruptedFinaliser()
        del finaliser
        assert _interrupt.pending() and reached == []
        with pytest.raises(KeyboardInterrupt):
            _interrupt.check()
        _interrupt.clear()
        finaliser = FailingFinaliser()
        del finaliser
        assert reached == [ValueError]
    finally:
        _interrupt.clear()
        _interrupt.restore(previous)
    assert sys.unraisablehook is not _interrupt._quiet_about_pending_interrupts


@pytest.mark.slow
@pytest.mark.parametrize("delay_s", [1.0, 3.0])
def test_ctrl_c_soon_after_optimize_starts_ends_it_with_130_and_a_line(tmp_path, delay_s):
    """SIGINT while JAX imports or the step is traced and compiled (seconds after the
    start): exit 130 with one line, no traceback, and nothing in the folder but the run's
    record. A small study (a rigid head, 256 samples): a signal that arrives during an XLA
    compile takes effect when the compile returns, so a short compile keeps the wait short."""
    config = tmp_path / "c.toml"
    config.write_text(
        '[scenario]\nkind = "drop"\nhead = "rigid"\nnum_samples = 256\n[objective]\nterms = {peak_force = 1.0}\n'
        "[output]\nplots = false\n"
    )
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HELMETOPT_NO_CACHE": "1", "JAX_PLATFORMS": "cpu"}
    # SIGINT handled as from a terminal: a suite run in the background hands its children SIGINT ignored.
    as_from_a_terminal = (
        "import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "sys.argv[0] = 'helmetopt'; runpy.run_module('helmetopt', run_name='__main__')"
    )
    command = [sys.executable, "-c", as_from_a_terminal, "optimize", "--config", str(config), "--out", str(out)]
    process = subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay_s)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("helmetopt: error: interrupted"), err
    if out.exists():
        assert not (out / "design.json").exists()
        assert json.loads((out / RUN_FILE).read_text())["status"] == "interrupted"


PACKAGE_IMPORTED = b"| helmetopt\n"
"""``python -X importtime``'s line for the package's import: its first line (the
start-up handler) has run. Before it the process is Python's own start-up and ``site``."""


def _start_drop_to_interrupt():
    """``python -m helmetopt drop`` with SIGINT at its default disposition (a suite run
    in the background hands its children SIGINT ignored, which Python keeps), stderr on
    a pipe, stdout discarded. Returns the pid and stderr's read end."""
    read, write = os.pipe()
    command = [sys.executable, "-X", "importtime", "-m", "helmetopt", "drop", "--speed", "5", "--stroke", "0.04"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HELMETOPT_NO_CACHE": "1", "JAX_PLATFORMS": "cpu"}
    pid = os.posix_spawn(
        sys.executable,
        command,
        env,
        file_actions=[(os.POSIX_SPAWN_DUP2, write, 2), (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0)],
        setsigdef=(signal.SIGINT,),
    )
    os.close(write)
    os.set_blocking(read, False)
    return pid, read


@pytest.mark.slow
def test_ctrl_c_at_any_moment_of_the_start_up_ends_the_command_with_130_and_one_line():
    """SIGINT from the package's first line to a few seconds in (imports, JAX's, the
    cache): exit 130 and one line, never a traceback. All drops run at once; each is
    signalled its delay after its package import, read off ``-X importtime``."""
    delays_s = [0.0, 0.01, 0.05, 0.1, 0.3, 1.0, 3.0]
    runs = [dict(zip(("pid", "fd"), _start_drop_to_interrupt()), delay=delay, err=b"") for delay in delays_s]
    deadline = time.monotonic() + 300
    while any("code" not in run for run in runs) and time.monotonic() < deadline:
        for run in (run for run in runs if "code" not in run):
            try:
                while chunk := os.read(run["fd"], 65536):
                    run["err"] += chunk
            except BlockingIOError:
                chunk = None
            if "imported" not in run and PACKAGE_IMPORTED in run["err"]:
                run["imported"] = time.monotonic()
            if "imported" in run and "sent" not in run and time.monotonic() >= run["imported"] + run["delay"]:
                os.kill(run["pid"], signal.SIGINT)
                run["sent"] = True
            if chunk == b"":  # stderr closed: the process is ending
                run["code"] = os.waitstatus_to_exitcode(os.waitpid(run["pid"], 0)[1])
                os.close(run["fd"])
        time.sleep(0.002)
    for run in runs:
        assert "code" in run, f"no exit within 300 s of SIGINT at {run['delay']} s"
        lines = [line for line in run["err"].decode().splitlines() if not line.startswith("import time:")]
        assert run.get("sent") and run["code"] == 130, (run["delay"], run["code"], lines)
        assert len(lines) == 1 and lines[0].startswith("helmetopt: error: interrupted"), (run["delay"], lines)


def test_only_the_command_line_installs_the_start_up_handler(monkeypatch):
    from helmetopt import _interrupt

    for argv, orig, expected in [
        (["-m"], ["python", "-m", "helmetopt", "drop"], True),
        (["-m"], ["python", "-m", "pytest"], False),
        (["/venv/bin/helmetopt", "drop"], None, True),
        (["/venv/bin/pytest"], None, False),
        (["-c"], ["python", "-c", "import helmetopt"], False),
    ]:
        monkeypatch.setattr(sys, "argv", argv)
        monkeypatch.setattr(sys, "orig_argv", orig or argv)
        assert _interrupt._is_command_line() is expected, argv


# --- each command's results pass the checks ---------------------------------------------

ABSURD_DROP = {"stroke_used_m": 0.198, "hic15": 3.9e23, "solver_succeeded": True, "impact_ended": True}
"""The issue's report of ``[scenario] atol = 1e10`` on a 0.04 m damper."""


def _one_exit_3_line(capsys, call) -> str:
    with pytest.raises(SystemExit) as exit_:
        call()
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("helmetopt: error:")]
    assert exit_.value.code == 3 and len(errors) == 1, errors
    return errors[0]


def test_drop_and_export_refuse_a_drop_whose_stroke_the_energy_cannot_reach(capsys, monkeypatch):
    from helmetopt.cli import _drops
    from helmetopt.models.head import RigidHead
    from helmetopt.models.pads.fluid import FluidDamper

    summary = _drop_metrics(**ABSURD_DROP) | {"history": {}}
    monkeypatch.setattr(_drops._cache, "cached_jit", lambda name, fn: lambda *args: SimpleNamespace(**summary))
    pad = FluidDamper.constant_force(4.54, 0.04)
    line = _one_exit_3_line(capsys, lambda: _drops.simulate_drop(RigidHead(4.54), pad, 7.0, "drop-test"))
    assert line.startswith(
        "helmetopt: error: the drop gives no valid result: 7 m/s: stroke used 0.198 m is past the pad's 0.04 m"
    )


def test_evaluate_and_compare_refuse_a_matrix_result_past_the_end_stop_s_reach(capsys):
    from helmetopt.cli._matrix import check_matrix_result

    matrix = SimpleNamespace(
        max_stroke_m=np.array([0.04, 0.04]),
        speed_m_s=np.array([5.5, 9.3]),
        impact_energy_J=lambda: 0.5 * 15.5 * np.array([5.5, 9.3]) ** 2,  # a 15.5 kg ram
        location_index=np.array([0, 0]),
        test_labels=lambda: ["A @ 5.5 m/s", "A @ 9.3 m/s"],
    )
    sound = {"stroke_used_m": np.array([0.03, 0.0401]), "hic15": np.array([100.0, 300.0])}
    check_matrix_result(matrix, sound, "liquid")  # 0.1 mm into the end stop at 670 J is within its reach
    absurd = sound | {"stroke_used_m": np.array([0.03, 0.198])}
    line = _one_exit_3_line(capsys, lambda: check_matrix_result(matrix, absurd, "liquid"))
    assert line.startswith("helmetopt: error: liquid gives no valid result: A @ 9.3 m/s: stroke used 0.198 m")
    unconverged = sound | {"newton_residual": np.array([1e-5, 0.3])}
    line = _one_exit_3_line(capsys, lambda: check_matrix_result(matrix, unconverged, "liquid"))
    assert "A @ 9.3 m/s: the solver's Newton iterations did not converge" in line


def test_every_command_s_result_carries_the_newton_residual_its_check_reads():
    """The fields the result checks see (evaluate, compare, optimize's report, the
    certification drops, sweep) include the solver's Newton residual."""
    from helmetopt.scenarios.certification import DropMetrics
    from helmetopt.scenarios.drop_fast import DropPeaks
    from helmetopt.scenarios.matrix import MatrixMetrics
    from helmetopt.scenarios.sweep import SWEEP_FIELDS

    for fields in (
        MatrixMetrics.__dataclass_fields__,
        DropMetrics.__dataclass_fields__,
        DropPeaks.__dataclass_fields__,
    ):
        assert "newton_residual" in fields
    assert "newton_residual" in SWEEP_FIELDS


def test_optimize_refuses_to_report_a_design_whose_metrics_are_not_finite(unchecked_types):
    from helmetopt.optimize.study import SolverFailure, _check_results

    design = SimpleNamespace(max_stroke_m=lambda: np.array([0.04]))
    batch = SimpleNamespace(
        location_index=np.array([0, 0]),
        location_names=("drop",),
        speed_m_s=np.array([5.0, 7.0]),
        impact_energy_J=lambda: 0.5 * 4.54 * np.array([5.0, 7.0]) ** 2,
    )
    batch.stroke_limits_m = functools.partial(AbstractImpactBatch.stroke_limits_m, batch)  # the batches' own rule
    problem = SimpleNamespace(batch=batch, design=design, closed_form=design, scenarios=SimpleNamespace(scenarios={}))
    sound = {"stroke_used_m": np.array([0.03, 0.039]), "peak_force_N": np.array([1.0e3, 2.8e3])}
    reported = {"initial": sound, "final": sound | {"peak_force_N": np.array([1.0e3, np.nan])}, "closed_form": sound}
    with pytest.raises(SolverFailure, match="the optimised design gives no valid result: drop @ 7 m/s: peak_force_N"):
        _check_results(problem, SimpleNamespace(design=design), reported)
    _check_results(problem, SimpleNamespace(design=design), {label: sound for label in reported})
