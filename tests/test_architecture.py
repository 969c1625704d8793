"""The package's layering: an import graph read from the source (``ast``), and every module
importing on its own.

Floors, low to high. A module may import from its own floor or a lower one, never a higher
one, and no two components (a subpackage, or one top-level module) may import each other
in a cycle, whatever their floors.
"""

import ast
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "helmetopt"

FLOORS = {
    "helmetopt.constants": 0,
    "helmetopt._validate": 0,
    "helmetopt._errors": 0,
    "helmetopt._interrupt": 0,
    "helmetopt._plausibility": 0,
    "helmetopt._schema": 0,
    "helmetopt._smooth": 0,
    "helmetopt._atomic": 0,
    "helmetopt._x64": 0,
    "helmetopt._xla_flags": 0,
    "helmetopt._programs": 0,
    "helmetopt.parallel": 0,
    "helmetopt.data_files": 0,
    "helmetopt.solvers": 1,
    "helmetopt.models": 2,
    "helmetopt.metrics": 2,
    "helmetopt.scenarios": 3,
    "helmetopt.optimize": 4,
    "helmetopt.io": 5,
    "helmetopt.cli": 6,
    # The package's own __init__ and __main__ sit on top: they may import anything.
    "helmetopt": 7,
    "helmetopt.__main__": 7,
}


def module_names(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package, by dotted name (a package by its ``__init__``)."""
    names = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def imported_modules(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its source (function
    bodies included), each relative import resolved, ``from pkg import sub`` counted as
    an import of ``pkg.sub`` when ``sub`` is a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = here.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            targets = [base]
            targets += [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in known]
        else:
            continue
        found.update(target for target in targets if target in known)
    return found


def import_edges(names: dict[str, Path]) -> dict[str, set[str]]:
    """``module -> modules it loads``. Importing ``a.b.c`` also runs the packages ``a`` and
    ``a.b``: each is an edge too unless it is one of the importer's own parents (those are
    already running when the importer runs)."""
    known = set(names)
    edges = {}
    for name, path in names.items():
        own_parents = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
        targets = set()
        for target in imported_modules(name, path, known):
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                loaded = ".".join(parts[:i])
                if loaded in known and loaded not in own_parents and loaded != name:
                    targets.add(loaded)
        edges[name] = targets
    return edges


def component(name: str) -> str:
    """The layer unit a module belongs to: its subpackage, or itself at the top level."""
    parts = name.split(".")
    return ".".join(parts[:2])


def floor(name: str) -> int:
    unit = component(name)
    if unit not in FLOORS:
        raise AssertionError(f"{name}: component {unit} has no floor in tests/test_architecture.py")
    return FLOORS[unit]


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(edges.get(node, ())):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            members = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                members.append(member)
                if member == node:
                    break
            if len(members) > 1:
                found.append(sorted(members))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return found


def component_edges(edges: dict[str, set[str]]) -> dict[tuple[str, str], list[str]]:
    """``(importer component, imported component) -> the module-level edges behind it``."""
    units = {}
    for source, targets in edges.items():
        for target in targets:
            pair = (component(source), component(target))
            if pair[0] != pair[1]:
                units.setdefault(pair, []).append(f"{source} -> {target}")
    return units


def layer_violations(edges: dict[str, set[str]]) -> list[str]:
    return [
        f"{source} (floor {floor(source)}) imports {target} (floor {floor(target)})"
        for source, targets in sorted(edges.items())
        for target in sorted(targets)
        if floor(target) > floor(source)
    ]


def test_cli_commands_share_code_only_through_private_modules():
    """A command module (``cli/evaluate.py``) is not a library for another: what two
    commands share lives below the CLI or in a private ``cli/_*.py`` module. Only the
    dispatcher (``main``) and the command reference (``reference``, which reads
    main's parser) import the commands."""
    dispatchers = {"helmetopt.cli.main", "helmetopt.cli.reference"}
    shared = {
        f"{source} -> {target}"
        for source, targets in import_edges(module_names()).items()
        if source.startswith("helmetopt.cli.") and source not in dispatchers
        for target in targets
        if target.startswith("helmetopt.cli.") and not target.rpartition(".")[2].startswith("_")
    }
    assert shared == set()


def test_every_component_has_a_floor():
    for name in module_names():
        floor(name)


def test_no_upward_imports():
    assert layer_violations(import_edges(module_names())) == []


def test_no_cycles_between_components():
    units = component_edges(import_edges(module_names()))
    graph = {}
    for source, target in units:
        graph.setdefault(source, set()).add(target)
    found = cycles(graph)
    detail = {
        tuple(members): [edge for (s, t), why in units.items() if s in members and t in members for edge in why]
        for members in found
    }
    assert found == [], detail


def test_no_module_cycles():
    assert cycles(import_edges(module_names())) == []


SETTINGS_CONSUMERS = (
    "helmetopt.solvers",
    "helmetopt.models",
    "helmetopt.metrics",
    "helmetopt.scenarios",
    "helmetopt.optimize",
)
"""The layers below io: each reads settings typed by its own floor or one below, never a
config object io built (the import checks cannot see a value passed down untyped)."""


def untyped_settings_parameters(names: dict[str, Path]) -> list[str]:
    """``module.function(parameter)`` for every parameter named ``config``,
    ``settings`` or ``*_config`` / ``*_settings`` in :data:`SETTINGS_CONSUMERS` that has
    no type annotation."""
    found = []
    for name, path in sorted(names.items()):
        if component(name) not in SETTINGS_CONSUMERS:
            continue
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            arguments = node.args
            for argument in arguments.posonlyargs + arguments.args + arguments.kwonlyargs:
                settings_like = argument.arg in ("config", "settings") or argument.arg.endswith(
                    ("_config", "_settings")
                )
                if settings_like and argument.annotation is None:
                    found.append(f"{name}.{node.name}({argument.arg})")
    return found


def test_settings_pass_down_typed():
    assert untyped_settings_parameters(module_names()) == []


def test_the_settings_check_catches_a_duck_typed_config(tmp_path):
    package = _write_package(
        tmp_path,
        {
            "__init__.py": "",
            "optimize/__init__.py": "",
            "optimize/problem.py": "def build(config):\n    return config.design\n"
            "def typed(settings: int, other_settings: str):\n    pass\n",
        },
    )
    assert untyped_settings_parameters(module_names(package)) == ["helmetopt.optimize.problem.build(config)"]


def _write_package(root: Path, files: dict[str, str]) -> Path:
    for relative, text in files.items():
        path = root / "helmetopt" / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root / "helmetopt"


def test_the_checks_catch_an_upward_import_and_a_cycle(tmp_path):
    """The io.results -> cli._common -> cli (package) -> cli.export -> io.results loop
    that this test was written against, rebuilt in miniature: both checks must see it."""
    package = _write_package(
        tmp_path,
        {
            "__init__.py": "",
            "io/__init__.py": "",
            "io/results.py": "from ..cli._common import to_jsonable\n",
            "cli/__init__.py": "from .main import main\n",
            "cli/main.py": "from . import export\n",
            "cli/export.py": "from ..io.results import read_design_locations\n",
            "cli/_common.py": "",
        },
    )
    edges = import_edges(module_names(package))
    assert "helmetopt.cli" in edges["helmetopt.io.results"]  # the package __init__ runs too
    assert layer_violations(edges) == [
        "helmetopt.io.results (floor 5) imports helmetopt.cli (floor 6)",
        "helmetopt.io.results (floor 5) imports helmetopt.cli._common (floor 6)",
    ]
    assert cycles(edges) == [["helmetopt.cli", "helmetopt.cli.export", "helmetopt.cli.main", "helmetopt.io.results"]]


# --- every module imports on its own ---------------------------------------------------

# One fresh interpreter loads the third-party libraries (and no helmetopt module), then
# forks one child per helmetopt module; each child imports that module first, so its
# import sees the package exactly as a fresh `python -c "import helmetopt.x.y"` would:
# nothing of helmetopt loaded, x64 not yet switched on, third-party modules unchanged by
# us. The parent loads the third-party submodules that helmetopt's modules import too
# (matplotlib's figure alone takes ~0.8 s), so a child costs helmetopt's own import only.
# No JAX backend exists in the parent (importing jax creates none), so the forks copy no
# runtime threads.
_FORK_SERVER = r"""
import importlib, os, sys, traceback
import numpy, jax, jax.numpy, equinox, diffrax, optimistix, optax, jaxtyping, matplotlib
import matplotlib.figure, mpl_toolkits.mplot3d, jax.scipy.linalg, jax.experimental.multihost_utils, tomllib
assert not [m for m in sys.modules if m == "helmetopt" or m.startswith("helmetopt.")]
import compileall
sys.pycache_prefix = os.environ["HELMETOPT_TEST_BYTECODE"]  # after the libraries, which keep their own
compileall.compile_dir("helmetopt", quiet=1)  # so that no child compiles a source
names = sys.argv[1:]
failed = []
running = {}
def reap():
    pid, status = os.wait()
    name = running.pop(pid)
    if status != 0:
        failed.append(name)
for name in names:
    while len(running) >= 2:
        reap()
    pid = os.fork()
    if pid == 0:
        try:
            importlib.import_module(name)
        except BaseException:
            sys.stderr.write(f"--- {name}\n" + traceback.format_exc())
            sys.stderr.flush()
            os._exit(1)
        os._exit(0)
    running[pid] = name
while running:
    reap()
print("FAILED:" + ",".join(failed))
"""


def _standalone_import_failures(names: list[str], pythonpath: Path) -> tuple[list[str], str]:
    env = dict(os.environ, PYTHONPATH=str(pythonpath), JAX_PLATFORMS="cpu")
    # Bytecode in a private folder (compiled once by the parent): the children import
    # alike, without compiling the modules' sources over and over.
    with tempfile.TemporaryDirectory(prefix="helmetopt-pyc-") as bytecode:
        env["HELMETOPT_TEST_BYTECODE"] = bytecode
        result = subprocess.run(
            [sys.executable, "-c", _FORK_SERVER, *names],
            capture_output=True,
            text=True,
            env=env,
            timeout=240,
            cwd=pythonpath,
        )
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip().splitlines()[-1]
    assert line.startswith("FAILED:"), result.stdout
    failed = [name for name in line.removeprefix("FAILED:").split(",") if name]
    return failed, result.stderr


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_every_module_imports_standalone():
    names = [name for name in module_names() if name != "helmetopt.__main__"]
    failed, log = _standalone_import_failures(names, ROOT)
    assert failed == [], log


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_the_standalone_check_catches_an_import_cycle(tmp_path):
    _write_package(
        tmp_path,
        {
            "__init__.py": "",
            "io/__init__.py": "",
            "io/results.py": "from ..cli._common import to_jsonable\ndef read_design_locations(): pass\n",
            "cli/__init__.py": "from .main import main\n",
            "cli/main.py": "from . import export\nmain = None\n",
            "cli/export.py": "from ..io.results import read_design_locations\n",
            "cli/_common.py": "to_jsonable = None\n",
        },
    )
    failed, log = _standalone_import_failures(["helmetopt.io.results", "helmetopt.cli"], tmp_path)
    assert failed == ["helmetopt.io.results"], log
    assert "circular import" in log


def test_main_module_runs():
    """``helmetopt/__main__.py`` runs the CLI, so it is imported by running it."""
    result = subprocess.run(
        [sys.executable, "-m", "helmetopt", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert result.returncode == 0, result.stderr
