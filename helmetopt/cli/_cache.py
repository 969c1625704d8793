"""JAX's persistent compilation cache for the command line.

A repeat command loads its compiled simulations from disk instead of compiling them
again. The folder is ``$HELMETOPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/helmetopt/jax``,
else ``~/.cache/helmetopt/jax``; ``--no-cache`` (or ``HELMETOPT_NO_CACHE=1``) skips it.
Tracing the Python code still runs on every call: only XLA's compilation is saved.
The folder is not trimmed (JAX's size limit needs the ``filelock`` package): delete it
to reclaim the space.
"""

import os
import types
from pathlib import Path

CACHE_DIR_ENV = "HELMETOPT_CACHE_DIR"
NO_CACHE_ENV = "HELMETOPT_NO_CACHE"
MIN_COMPILE_TIME_S = 0.0
"""Every compilation is written: a run also compiles a dozen small array operations
(about 50 ms each), which a cache read serves in a few milliseconds."""

_active: Path | None = None


def cache_dir() -> Path:
    """The folder the cache uses (created on first write)."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "helmetopt" / "jax"


def disabled_by_environment() -> bool:
    return os.environ.get(NO_CACHE_ENV, "").lower() in ("1", "true", "yes", "on")


def enable() -> Path:
    """Point JAX's persistent compilation cache at :func:`cache_dir` (once per process;
    a folder the user set through JAX's own ``JAX_COMPILATION_CACHE_DIR`` wins)."""
    global _active
    if _active is None:
        import jax

        if jax.config.jax_compilation_cache_dir is None:
            jax.config.update("jax_compilation_cache_dir", str(cache_dir()))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
        _active = Path(jax.config.jax_compilation_cache_dir)
    return _active


def active() -> bool:
    """Whether this process has the persistent cache on."""
    return _active is not None


def compiled_before(key: str) -> bool:
    """Whether a run that compiles ``key`` (a name of what is compiled) finished with the
    cache on, for this helmetopt and JAX: a cache miss is then unlikely."""
    return _active is not None and _stamp(key).exists()


def remember_compiled(key: str) -> None:
    if _active is not None:
        stamp = _stamp(key)
        try:
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.touch()
        except OSError:  # a read-only cache costs a message, not the result
            pass


def _stamp(key: str) -> Path:
    import jax

    from .. import __version__

    return _active / "helmetopt-compiled" / f"{key}-helmetopt{__version__}-jax{jax.__version__}"


def cached_jit(name: str, fn):
    """``fn`` compiled as ``equinox.filter_jit`` would (arrays traced, the rest static),
    with its traced program kept in the cache folder: a repeat call with the same
    static arguments and array shapes skips tracing as well as compiling. ``fn`` returns
    a dict of arrays (a stored program rebuilds plain containers only); the call returns
    a namespace with those names as attributes.

    The program is keyed by ``name``, the arguments' structure, static values, shapes
    and dtypes, the source of helmetopt and the versions of JAX and its libraries, so an
    edit to the code or an upgrade traces afresh. Static values whose text names an
    object's address cannot be keyed: those calls are traced every time."""
    import equinox as eqx

    plain = eqx.filter_jit(fn)

    def call(*args):
        return types.SimpleNamespace(**_call(*args))

    def _call(*args):
        if _active is None:
            return plain(*args)
        import jax

        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        key = _program_key(name, treedef, static, leaves)
        if key is None:
            return plain(*args)
        path = _active / "helmetopt-programs" / f"{key}.pickle"
        exported = _load_program(path)
        if exported is None:

            def flat(leaves):
                return fn(*eqx.combine(jax.tree.unflatten(treedef, leaves), static))

            exported = jax.export.export(jax.jit(flat))(leaves)
            _store_program(path, exported)
        return jax.jit(exported.call)(leaves)

    return call


def fields(module) -> dict:
    """A dataclass's (an Equinox module's) fields by name: what a function given to
    :func:`cached_jit` returns."""
    import dataclasses

    return {field.name: getattr(module, field.name) for field in dataclasses.fields(module)}


_LIBRARIES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy")


def _program_key(name: str, treedef, static, leaves) -> str | None:
    import hashlib
    import importlib.metadata

    import jax

    statics = repr(jax.tree.leaves(static))
    structure = str(treedef)
    if " at 0x" in statics or " at 0x" in structure:
        return None
    versions = []
    for library in _LIBRARIES:
        try:
            versions.append(f"{library}={importlib.metadata.version(library)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{library}=none")
    shapes = [(leaf.shape, str(leaf.dtype), bool(getattr(leaf, "weak_type", False))) for leaf in leaves]
    text = "\n".join([name, structure, statics, repr(shapes), jax.default_backend(), *versions, _source_digest()])
    return f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:32]}"


_digest: str | None = None


def _source_digest() -> str:
    """A hash of helmetopt's code and data files: what a traced program depends on."""
    global _digest
    if _digest is None:
        import hashlib

        package = Path(__file__).resolve().parent.parent
        h = hashlib.sha256()
        for path in sorted(package.rglob("*")):
            if path.is_file() and path.suffix in (".py", ".toml", ".json"):
                h.update(str(path.relative_to(package)).encode())
                h.update(path.read_bytes())
        _digest = h.hexdigest()
    return _digest


def _load_program(path: Path):
    """The exported program at ``path``, or None (absent, or unreadable: traced afresh)."""
    import pickle

    try:
        return pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
        return None


def _store_program(path: Path, exported) -> None:
    """Write ``exported`` atomically (a concurrent run reads a whole file or none)."""
    import dataclasses
    import os
    import pickle
    import tempfile

    try:
        # The VJP builder is a closure; forward calls do not need it.
        data = pickle.dumps(dataclasses.replace(exported, _get_vjp=None))
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, delete=False) as handle:
            handle.write(data)
        os.replace(handle.name, path)
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass  # not cached: the next run traces again
