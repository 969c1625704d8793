import collections
import gc
import os
import tempfile
from pathlib import Path

# Python's cyclic collector runs every 700 net allocations by default, and JAX's tracing
# allocates millions of small objects: with 100,000 the suite's processes trace and build
# their problems in less CPU time at the same peak memory (benchmarks/RESULTS.md, "The
# suite at XLA's optimisation level 0"). The older generations keep their ratios.
gc.set_threshold(100_000, 10, 10)

# In-process CLI calls keep the user's compilation cache out of the suite (tests of the
# cache give it a temporary folder).
os.environ.setdefault("HELMETOPT_NO_CACHE", "1")

# XLA's optimisation level 0 for the suite's programs, before anything starts JAX's backend.
from xla_level import use_the_suite_level  # noqa: E402

use_the_suite_level()

import pytest  # noqa: E402

# First, before anything starts JAX's backend: the package's import sets the XLA flags
# and float64 that its users get (helmetopt/_xla_flags.py, helmetopt/_x64.py). It imports
# no library itself, so the bytecode loading below still applies.
import helmetopt  # noqa: E402, F401


def _load_libraries_from_their_bytecode() -> None:
    """Import the libraries helmetopt uses before any helmetopt module that uses them
    (the package's ``__init__`` imports none). jaxtyping's import
    hook (pyproject's ``--jaxtyping-packages``) renames the bytecode cache's files while
    it runs a helmetopt module, so a library first imported from inside one misses its
    ``.pyc`` and is compiled from source, in every worker (~5 CPU-s each). Loaded here
    first, they come from their bytecode; beartype's checker code loads on first use, so
    one checked function is decorated as the hook decorates helmetopt's."""
    import beartype
    import diffrax  # noqa: F401
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import jaxtyping
    import lineax  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import mpl_toolkits.mplot3d  # noqa: F401
    import optax  # noqa: F401
    import optimistix  # noqa: F401

    checker = beartype.beartype(conf=beartype.BeartypeConf(is_pep484_tower=True))

    class Sample(eqx.Module):
        value: jaxtyping.Float[jax.Array, " n"]

    def sample(x: jaxtyping.Float[jax.Array, " n"], y: float = 1.0) -> Sample:
        return Sample(x * y)

    jaxtyping.jaxtyped(typechecker=checker)(sample)(jnp.ones(2))


_load_libraries_from_their_bytecode()


@pytest.fixture
def unchecked_types():
    """The test runs without the suite's runtime type checks (pyproject's
    ``--jaxtyping-packages``): for tests of the one-line errors a caller gets for a wrong
    shape or type, which an annotation would otherwise refuse first."""
    import jaxtyping

    jaxtyping.config.update("jaxtyping_disable", True)
    yield
    jaxtyping.config.update("jaxtyping_disable", False)


def _share_compilations_between_workers() -> None:
    """One XLA compilation cache for the whole run, in a temporary folder that the
    pytest-xdist workers of this run share (they have one ``PYTEST_XDIST_TESTRUNUID``):
    a function another worker has compiled is loaded, not compiled again. The cache
    holds XLA's compiled code only, so every test still traces and runs its own code."""
    import jax

    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if run is None or jax.config.jax_compilation_cache_dir is not None:
        return
    folder = Path(tempfile.gettempdir()) / f"helmetopt-test-xla-{run}"
    folder.mkdir(exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


_share_compilations_between_workers()


SHARED_COMPILES = (
    dict.fromkeys(
        ("test_design_loop.py", "test_design_gradients.py", "test_cli_optimize.py", "test_design_closed_form.py"),
        "the small drop design problem",
    )
    | dict.fromkeys(
        (
            "test_pads.py",
            "test_pad_rebound.py",
            "test_cli_drop.py",
            "test_lsdyna_drop.py",
            "test_padfit.py",
            "test_xla_flags.py",
        ),
        "the pad-piece drops and helmetopt drop's drops",
    )
    | dict.fromkeys(("test_constraints.py", "test_pareto.py"), "the thinnest damper under a force ceiling")
    | dict.fromkeys(
        ("test_exponential_dirk.py", "test_drop_fast.py", "test_energy_balance.py", "test_drop_closed_form.py"),
        "tests/reference_drops.py's drops",
    )
    | dict.fromkeys(("test_liner_design.py", "test_lsdyna_liner.py"), "the liner's 8-knot damper drop")
    | dict.fromkeys(
        ("test_liner_commands.py", "test_sweep3d.py", "test_cli_impactor3d.py"),
        "the two-row 3-D evaluate program of an 8-knot design",
    )
    | dict.fromkeys(("test_matrix.py", "test_strain.py", "test_sharding.py"), "tests/matrix_program.py's batch")
    | dict.fromkeys(("test_cli_evaluate.py", "test_cli_optimize_matrix.py"), "the built-in helmets' matrix program")
)
"""Test files that compile the same program (tests/design_problem.py's step, whose
tracing alone takes tens of seconds; scenarios.pad_drop's drops and cli._drops' drop of a
head onto any built-in pad or a four-knot design damper; tests/ceiling_problem.py's step;
tests/reference_drops.py's drops; a liner damper's ``drop``; scenarios.impactor3d_score's
scored_fields3d of two rows: evaluate --model 3d and a 3-D sweep's chunks;
tests/matrix_program.py's foam matrix with its gradient; cli._matrix's program of the
built-in helmets and fits over the 24 tests),
by file name: one pytest-xdist worker runs each group, so the program is traced and
compiled once. The run's shared XLA cache (above) saves only XLA's part of a compile, not
tracing."""


def _work_unit(path) -> str:
    """What one worker runs together: the file, or its :data:`SHARED_COMPILES` group."""
    return SHARED_COMPILES.get(Path(path).name, str(path))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """``--dist loadfile``, with the files of a :data:`SHARED_COMPILES` group as one unit."""
    if config.getoption("dist") != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class SharedCompileScheduling(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _work_unit(nodeid.split("::", 1)[0])

    return SharedCompileScheduling(config, log)


def pytest_collection_modifyitems(config, items):
    """Work units (:func:`_work_unit`) with the most slow tests first. pytest-xdist
    (``--dist loadfile --no-loadscope-reorder``, pyproject.toml) hands them out in this order, so
    the long files start first and the quick ones fill in at the end (longest first);
    its default order, by number of tests, sends the files of one long optimisation
    last, and one worker then runs them while the other idles."""
    slow = collections.Counter(_work_unit(item.path) for item in items if item.get_closest_marker("slow"))
    collected = {unit: i for i, unit in enumerate(dict.fromkeys(_work_unit(item.path) for item in items))}
    items.sort(key=lambda item: (-slow[_work_unit(item.path)], collected[_work_unit(item.path)]))
