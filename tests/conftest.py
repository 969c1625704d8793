import collections
import os
import tempfile
from pathlib import Path

# In-process CLI calls keep the user's compilation cache out of the suite (tests of the
# cache give it a temporary folder).
os.environ.setdefault("HELMETOPT_NO_CACHE", "1")

import helmetopt  # noqa: E402, F401  (float64 on before any test builds arrays)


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


def pytest_collection_modifyitems(config, items):
    """Files with the most slow tests first. pytest-xdist (``--dist loadfile
    --no-loadscope-reorder``, pyproject.toml) hands out whole files in this order, so
    the long files start first and the quick ones fill in at the end (longest first);
    its default order, by number of tests, sends the files of one long optimisation
    last, and one worker then runs them while the other idles."""
    slow = collections.Counter(item.path for item in items if item.get_closest_marker("slow"))
    collected = {path: i for i, path in enumerate(dict.fromkeys(item.path for item in items))}
    items.sort(key=lambda item: (-slow[item.path], collected[item.path]))
