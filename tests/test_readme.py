"""The README's examples, so that the user guide cannot rot.

Every ``helmetopt`` command in a ```bash block is parsed by the real parser (a renamed
flag, a dropped choice or a bad value fails here), and run in-process in a temporary
folder unless :data:`NOT_RUN` names it with the reason and the test that covers it
instead: there, the command would take longer than this whole test may (each compiles
its own program, 10-40 s, or runs minutes). The input files the examples name
(``record.csv``, ``run1/design.json``) are written first, as a user would have them.
Other programs in the blocks (``pip``, ``python -m pytest``) are not run: ``.ci/run``
runs those lines. Every ```python block runs with ``exec`` in the temporary folder, and
a ``# -> text`` comment on a line that prints is the output it must print.
"""

import contextlib
import io
import json
import re
import shlex
from pathlib import Path

import pytest

from helmetopt.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()

NOT_RUN = {
    "helmetopt optimize": "minutes of optimisation (tests/test_cli_optimize.py runs short ones)",
    "helmetopt sweep": "1e5-1e6 impacts (tests/test_sweep.py runs 20)",
    "helmetopt evaluate": "a 24-test matrix program per helmet, 15-40 s each (tests/test_cli_evaluate.py)",
    "helmetopt compare": "two matrix evaluations (tests/test_cli_evaluate.py)",
    "helmetopt fit-pad": "needs measured drop CSVs and fits for 400 steps (tests/test_padfit.py)",
    "helmetopt drop --head thim-ap": "THIM's own drop program (tests/test_cli_drop.py runs THIM drops)",
    "helmetopt drop --design": "needs an optimised results/design.json (tests/test_cli_drop.py)",
    "helmetopt drop --pad air": "the air pad's own drop program (tests/test_pad_rebound.py)",
    "helmetopt ocp --direction ap --speed 7.4": "the JAX solver's program, about 30 s (tests/test_ocp.py)",
}
"""Command prefix -> why it is parsed but not run here, and which test runs its kind."""

OUTPUT = {"--formulation paper": "DEGENERATE"}
"""Command fragment -> text its output must hold (what the README's comment promises)."""


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def _commands() -> list[str]:
    """Every ``helmetopt ...`` command of the bash blocks, comments dropped, continued
    lines joined, ``&&`` chains split."""
    commands = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words and words[0] == "helmetopt":
                    commands.append(shlex.join(words))
    return commands


COMMANDS = _commands()


def _record(folder: Path) -> None:
    """``record.csv``: a 100 g, 10 ms half-sine with a 20 rad/s rotation, at 10 kHz."""
    import numpy as np

    time_s = np.arange(0.0, 0.03, 1e-4)
    accel_g = np.where(time_s <= 0.01, 100 * np.sin(np.pi * time_s / 0.01), 0.0)
    omega = 20 * np.sin(np.pi * np.minimum(time_s / 0.02, 1.0))
    rows = "".join(f"{t:.6f},{a:.9g},0,0,0,{w:.9g},0\n" for t, a, w in zip(time_s, accel_g, omega))
    (folder / "record.csv").write_text("time_s,ax_g,ay_g,az_g,wx_rad_s,wy_rad_s,wz_rad_s\n" + rows)


def _design(folder: Path) -> None:
    """``run1/design.json``: one damper, the closed-form schedule sampled at 4 knots."""
    from helmetopt.models.pads.fluid import DEFAULT_HYDRAULIC_CONSTANT_N_S2_M2 as K_H

    stroke_m, fractions = 0.04, [0.0, 0.4, 0.8, 0.95]
    area_0 = (2 * stroke_m * K_H / 4.54) ** 0.5
    record = {
        "knot_stroke_m": [f * stroke_m for f in fractions],
        "area_m2": [area_0 * (1 - f) ** 0.5 for f in fractions],
        "k_h": K_H,
        "max_stroke_m": stroke_m,
    }
    (folder / "run1").mkdir()
    (folder / "run1" / "design.json").write_text(json.dumps(record))


def test_the_readme_has_the_examples_this_test_reads():
    assert len(COMMANDS) >= 25 and _blocks("python")
    assert any(c.startswith("helmetopt metrics") for c in COMMANDS)
    stale = [prefix for prefix in NOT_RUN if not any(c.startswith(prefix) for c in COMMANDS)]
    assert stale == [], f"NOT_RUN names commands the README no longer has: {stale}"


@pytest.mark.parametrize("command", COMMANDS)
def test_every_readme_command_parses(command):
    from helmetopt.cli.main import build_parser

    words = shlex.split(command)[1:]
    parser = build_parser(everything=True)
    if "--help" in words:
        with pytest.raises(SystemExit) as done, contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(words)
        assert done.value.code == 0
    else:
        assert callable(parser.parse_args(words).run)


@pytest.mark.slow
def test_the_readme_examples_run(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    _record(tmp_path)
    _design(tmp_path)
    run = [c for c in COMMANDS if not c.startswith(tuple(NOT_RUN))]
    assert any(c.startswith("helmetopt export-lsdyna") for c in run) and any("--json" in c for c in run)
    for command in run:
        words = shlex.split(command)[1:]
        if "--solver" in words and "casadi" in words:
            pytest.importorskip("casadi")
        try:
            code = main(words)
        except SystemExit as done:
            code = done.code
        out, err = capfd.readouterr()
        assert code == 0, f"{command}: exit {code}\n{err}"
        if "--json" in words:
            json.loads(out)  # exactly one JSON object
        for fragment, text in OUTPUT.items():
            if fragment in command:
                assert text in out, command
    assert (tmp_path / "damper.k").read_text().startswith("*KEYWORD")
    for block in _blocks("python"):
        expected = [line.split("# -> ", 1)[1].strip() for line in block.splitlines() if "# -> " in line]
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(block, "README.md python block", "exec"), {})
        assert printed.getvalue().split("\n")[: len(expected)] == expected
