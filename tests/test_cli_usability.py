"""The command line's daily-loop behaviour: fast help, unit-slip hints, progress on
stderr only, pure JSON on stdout, and the cache of traced programs."""

import ctypes
import importlib.metadata
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax.numpy as jnp
import pytest

from helmetopt import InputError
from helmetopt._plausibility import RANGES, implausible, implausible_config
from helmetopt.cli import _cache, _progress, main
from helmetopt.cli._common import stdout_to_stderr
from helmetopt.io.config import load_config
from helmetopt.optimize.settings import StudySettings

ROOT = Path(__file__).resolve().parent.parent


def test_help_and_version_import_no_numerical_library():
    code = textwrap.dedent(
        """
        import importlib, sys
        cli = importlib.import_module("helmetopt.cli.main")
        for argv in (["--version"], ["--help"], ["drop", "--help"], ["metrics", "--help"]):
            try:
                cli.main(argv)
            except SystemExit as exit_:
                assert exit_.code == 0, (argv, exit_.code)
        heavy = [name for name in ("jax", "numpy", "equinox", "diffrax", "matplotlib") if name in sys.modules]
        assert not heavy, heavy
        """
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 0, result.stderr
    try:
        version = importlib.metadata.version("helmetopt")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    assert result.stdout.startswith(f"helmetopt {version}\n")


def test_a_stroke_in_millimetres_is_refused_with_the_metre_value(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["drop", "--speed", "5", "--stroke", "40"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("helmetopt: error: argument --stroke: 40 m ")
    assert "did you mean 0.04 m (40 mm)?" in err


@pytest.mark.parametrize(
    "quantity, value, hint",
    [
        ("speed_m_s", 25.0, "6.944 m/s (25 km/h)"),
        ("mass_kg", 4540.0, "4.54 kg (4540 g)"),
        ("pad_area_m2", 36.0, "0.0036 m^2 (36 cm^2)"),
        ("orifice_area_m2", 10.0, "1e-05 m^2 (10 mm^2)"),
        ("pad_area_m2", 5000.0, "0.005 m^2 (5000 mm^2)"),
    ],
)
def test_unit_slips_get_the_value_that_was_meant(quantity, value, hint):
    message = implausible(quantity, value)
    assert message is not None and message.endswith(f"did you mean {hint}?")
    lo, hi = RANGES[quantity].low, RANGES[quantity].high
    assert implausible(quantity, (lo * hi) ** 0.5) is None


def test_the_defaults_are_plausible_and_a_config_stroke_in_mm_is_not(tmp_path):
    from helmetopt.models.head import HYBRID_III_HEAD_MASS_KG
    from helmetopt.scenarios.pad_drop import DROP_PIECE_AREA_M2

    assert implausible_config(StudySettings()) == []
    assert implausible("mass_kg", HYBRID_III_HEAD_MASS_KG) is None
    assert implausible("pad_area_m2", DROP_PIECE_AREA_M2) is None
    path = tmp_path / "mm.toml"
    path.write_text("[design]\nmin_stroke_m = 30\nmax_stroke_m = 40\n")
    with pytest.raises(InputError, match=r"\[design\] min_stroke_m = 30 is outside .*did you mean 0.03 m \(30 mm\)\?"):
        load_config(path)


@pytest.mark.parametrize(
    "line, message",
    [
        ("log_speed_sd = 1e300", r"\[robust\] log_speed_sd = 1e\+300 is outside \[1e-06, 5\] \(physical: "),
        ("max_speed_m_s = 110", r"\[robust\] max_speed_m_s = 110 is outside \[0.1, 20\] m/s \(physical: "),
    ],
)
def test_implausible_robust_distribution_is_refused(tmp_path, line, message):
    path = tmp_path / "robust.toml"
    path.write_text(f"[robust]\n{line}\n")
    with pytest.raises(InputError, match=message):
        load_config(path)


def test_c_level_output_goes_to_stderr_inside_the_redirect(capfd):
    libc = ctypes.CDLL(None)
    with stdout_to_stderr():
        libc.printf(b"banner from C\n")  # buffered by C's stdio, as IPOPT's banner is
    print("result")
    out, err = capfd.readouterr()
    assert out == "result\n"
    assert "banner from C" in err


def test_ocp_casadi_json_is_the_only_thing_on_stdout(capfd):
    """The README's degenerate-paper-formulation example, under IPOPT (the case of
    tests/test_ocp.py's IPOPT test, so the two share their compilations)."""
    pytest.importorskip("casadi")
    args = ["ocp", "--solver", "casadi", "--json", "--formulation", "paper", "--objective", "delta"]
    assert main([*args, "--direction", "ap", "--speed", "5.5", "--stroke", "0.05", "--nodes", "20"]) == 0
    out, err = capfd.readouterr()
    payload = json.loads(out)
    assert payload["solver"] == "casadi" and len(payload["force_N"]) == 20
    assert payload["degenerate"] is True
    assert "ocp: solving with IPOPT" in err


def test_quiet_silences_progress_and_the_note_tracks_the_cache(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(_cache, "_active", None)
    with _progress.phase("work", compiles="unit-test"):
        pass
    assert "work (compiling; the cache is off) ..." in capsys.readouterr().err
    monkeypatch.setattr(_cache, "_active", tmp_path)
    with _progress.phase("work", compiles="unit-test"):
        pass
    assert "(compiling: first run only; cached afterwards)" in capsys.readouterr().err
    with _progress.phase("work", compiles="unit-test"):
        pass
    assert "(compiled before: loading from the cache)" in capsys.readouterr().err
    _progress.set_quiet(True)
    try:
        with _progress.phase("work", compiles="unit-test"):
            _progress.say("a line")
    finally:
        _progress.set_quiet(False)
    assert capsys.readouterr().err == ""


def test_a_stored_program_serves_a_new_process_without_tracing(monkeypatch, tmp_path):
    from helmetopt import _programs

    monkeypatch.setattr(_programs, "_folder", tmp_path)
    traces = []

    def scaled(x, factor):
        traces.append(factor)
        return {"y": factor * jnp.sin(x)}

    x = jnp.linspace(0.0, 1.0, 5)
    first = _cache.cached_jit("unit-test", scaled)(x, 2.0)
    # A fresh wrapper stands for the next process: the program comes from the folder.
    again = _cache.cached_jit("unit-test", scaled)(x + 1.0, 2.0)
    assert traces == [2.0]
    assert jnp.allclose(first.y, 2.0 * jnp.sin(x)) and jnp.allclose(again.y, 2.0 * jnp.sin(x + 1.0))
    other = _cache.cached_jit("unit-test", scaled)(x, 3.0)  # a new static value is a new program
    assert traces == [2.0, 3.0] and jnp.allclose(other.y, 3.0 * jnp.sin(x))
    assert len(list((tmp_path / "helmetopt-programs").iterdir())) == 2


def test_the_docs_command_reference_is_the_parser_s():
    from helmetopt.cli.reference import reference_markdown

    page = (ROOT / "docs" / "commands.md").read_text()
    assert page == reference_markdown() + "\n", "regenerate: python -m helmetopt.cli.reference > docs/commands.md"


def _json_commands() -> set[str]:
    """The commands whose parser has a ``--json`` flag."""
    import argparse

    from helmetopt.cli.main import build_parser

    (commands,) = [a for a in build_parser(everything=True)._actions if isinstance(a, argparse._SubParsersAction)]
    return {
        name
        for name, parser in commands.choices.items()
        if any("--json" in action.option_strings for action in parser._actions)
    }


def _json_parsing_functions() -> dict[str, set[str]]:
    """``file::function`` -> the commands it runs with ``--json``, for every function in
    the tests that passes ``"--json"`` and parses what it reads with ``json.loads``, or
    calls a helper of its file that does (the in-process runs whose stdout must be
    exactly one JSON object). A command counts when ``"--json"`` is on its own command
    line: the first string of a list literal or of a call's arguments that holds it, of
    a list named ``args`` that ``args += [..., "--json"]`` extends, or of a list handed to
    such a helper. A command run without ``--json`` beside one run with it does not count."""
    import ast

    def strings(node):
        return {n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)}

    def texts(items):
        return [a.value for a in items if isinstance(a, ast.Constant) and isinstance(a.value, str)]

    def items(n):
        return n.elts if isinstance(n, ast.List) else n.args if isinstance(n, ast.Call) else []

    def calls(node):
        return {ast.unparse(n.func) for n in ast.walk(node) if isinstance(n, ast.Call)}

    def command_words(node, helpers):
        words, extended, named = set(), set(), {}
        for n in ast.walk(node):
            if "--json" in texts(items(n)):
                words.add(texts(items(n))[0])
            if isinstance(n, ast.Assign) and isinstance(n.value, ast.List) and texts(n.value.elts):
                named.update({t.id: texts(n.value.elts)[0] for t in n.targets if isinstance(t, ast.Name)})
            if isinstance(n, (ast.AugAssign, ast.BinOp)) and "--json" in strings(n):
                extended |= {x.id for x in ast.walk(n) if isinstance(x, ast.Name)}
            if isinstance(n, ast.Call) and ast.unparse(n.func) in helpers:
                words |= {texts(a.elts)[0] for a in n.args if isinstance(a, ast.List) and texts(a.elts)}
        return words | {command for name, command in named.items() if name in extended}

    found = {}
    for path in sorted((ROOT / "tests").glob("test_*.py")):
        functions = [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)]
        parsing = {f.name for f in functions if "--json" in strings(f) and "json.loads" in calls(f)}
        for function in functions:
            if function.name in parsing or calls(function) & parsing:
                found[f"{path.name}::{function.name}"] = command_words(function, parsing - {function.name})
    return found


def test_every_command_s_json_output_is_parsed_by_a_test():
    """Each test named here runs its command with ``--json`` and ``json.loads`` its
    stdout (extra text before or after the object fails the parse) and checks its keys;
    a new command with ``--json`` needs one."""
    functions = _json_parsing_functions()
    commands = _json_commands()
    assert {
        "drop",
        "evaluate",
        "compare",
        "metrics",
        "ocp",
        "optimize",
        "pareto",
        "sweep",
        "fit-pad",
        "export-lsdyna",
    } <= commands
    uncovered = sorted(c for c in commands if not any(c in strings for strings in functions.values()))
    assert uncovered == [], f"no test runs these commands with --json and parses their stdout: {uncovered}"
