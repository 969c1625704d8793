"""The examples of the README and of the docs site's pages (:data:`readme_examples.GUIDE`),
so that the user guide cannot rot.

Every ``helmetopt`` command in a ```bash block is parsed by the real parser (a renamed
flag, a dropped choice or a bad value fails here) and run in-process in a temporary
folder at a test's size (:data:`readme_examples.SIZES`: fewer impacts and iterations):
here, or, where :data:`readme_examples.RUN_ELSEWHERE` names a test, beside a test that
already compiles the command's programs (so that the example adds no compile of its
own). The input files the examples name (``record.csv``, ``run1/design.json``) are written
first, as a user would have them. Other programs in the blocks (``pip``, ``python -m
pytest``) are not run: ``.ci/run`` runs those lines. Every ```python block runs with
``exec`` in the temporary folder, and a ``# -> text`` comment on a line that prints is
the output it must print.
"""

import ast
import contextlib
import io
import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from readme_examples import COMMANDS, GUIDE, README, ROOT, RUN_ELSEWHERE, blocks, owner, run_command


def _elsewhere(command: str) -> bool:
    return owner(command) is not None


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
    assert len(COMMANDS) >= 25 and blocks("python")
    assert any(c.startswith("helmetopt metrics") for c in COMMANDS)
    stale = [prefix for prefix in RUN_ELSEWHERE if not any(owner(c) == prefix for c in COMMANDS)]
    assert stale == [], f"RUN_ELSEWHERE names commands the guide (README, docs/) no longer has: {stale}"
    # The README's own example: a gradient through a drop, checked where it prints.
    (gradient_example,) = [b for b in blocks("python", README) if "jax.value_and_grad" in b]
    assert "# -> True True" in gradient_example


def test_the_guide_s_pages_are_the_site_s():
    """Every page of docs/ is in mkdocs.yml's nav (so the commands parsed here from
    docs/ are the ones the site shows), and the README links to pages that exist."""
    nav = set(re.findall(r":\s*(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(), flags=re.M))
    pages = {page.removeprefix("docs/") for page in GUIDE if page.startswith("docs/")}
    assert pages == nav
    linked = re.findall(r"\]\((docs/[^)#]+\.md)", README)
    assert linked and all((ROOT / page).is_file() for page in linked)


def test_the_quickstart_is_the_two_commands_and_ci_runs_the_second():
    """Installing and running the main job, then installing the test extras and running
    the suite: two lines, the second the last line of ``.ci/run`` (which runs it in a
    fresh virtual environment)."""
    quickstart = README.split("## Quickstart\n", 1)[1].split("\n## ", 1)[0]
    block = blocks("bash", quickstart)[0]  # the first; "Everyday use" follows
    lines = block.strip().splitlines()
    assert lines == ["pip install -e . && helmetopt optimize", "pip install -e '.[test,casadi]' && python -m pytest"]
    assert (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1] == lines[1]


@pytest.mark.parametrize("prefix", RUN_ELSEWHERE)
def test_commands_run_elsewhere_are_run_there(prefix):
    """The test named for ``prefix`` exists and hands that prefix to ``run_commands``."""
    file, name = RUN_ELSEWHERE[prefix].split("::")
    tree = ast.parse((ROOT / "tests" / file).read_text())
    (function,) = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == name]
    runners = ("run_commands", "scaled_commands")
    calls = [n for n in ast.walk(function) if isinstance(n, ast.Call) and ast.unparse(n.func).endswith(runners)]
    given = {a.value for call in calls for a in call.args if isinstance(a, ast.Constant)}
    assert prefix in given, f"{RUN_ELSEWHERE[prefix]} does not call run_commands({prefix!r}, ...) or scaled_commands"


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
    run = [c for c in COMMANDS if not _elsewhere(c)]
    assert any(c.startswith("helmetopt export-lsdyna") for c in run) and any("--json" in c for c in run)
    for command in run:
        if "--solver casadi" in command:
            pytest.importorskip("casadi")
        run_command(command, capfd)
    assert (tmp_path / "damper.k").read_text().startswith("*KEYWORD")
    for page, text in GUIDE.items():
        for block in blocks("python", text):
            expected = [line.split("# -> ", 1)[1].strip() for line in block.splitlines() if "# -> " in line]
            printed, namespace = io.StringIO(), {}
            with contextlib.redirect_stdout(printed):
                exec(compile(block, f"{page} python block", "exec"), namespace)
            assert printed.getvalue().split("\n")[: len(expected)] == expected, page
            if "jax.value_and_grad" in block:  # the README's gradient through a drop
                gradient, norm, slope = (np.asarray(namespace[name]) for name in ("gradient", "norm", "slope"))
                assert np.all(np.isfinite(gradient)) and norm > 0
                assert slope == pytest.approx(norm, rel=1e-3)  # the central difference along it
