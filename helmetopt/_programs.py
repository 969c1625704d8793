"""Traced programs kept on disk, so that a repeat run skips tracing a function it has
run before (JAX's persistent compilation cache then serves its compilation).

Off until :func:`set_folder` names a folder; the command line does so together with
its compilation cache (:mod:`helmetopt.cli._cache`), library calls keep plain
``equinox.filter_jit``. Tracing a large function (the optimisation step's value and
gradient over the test matrix) costs far more than compiling it from the cache does.
"""

import functools
import hashlib
from pathlib import Path

_folder: Path | None = None
_notice = lambda line: None  # noqa: E731
_DIGEST = hashlib.sha256

PROGRAM_FOLDER = "helmetopt-programs"
"""Where, inside the folder :func:`set_folder` names, the programs are kept."""
PROGRAM_SUFFIX = ".jaxexport"
"""A stored program's file: a SHA-256 digest of the rest, then :meth:`jax.export.Exported.serialize`'s bytes."""

LIBRARIES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "optax", "numpy")
"""Their versions enter every program's key: an upgrade traces afresh."""


def set_folder(folder: Path | None, notice=None) -> None:
    """Keep programs in ``folder/helmetopt-programs`` (None: off), and remove the temporary
    files a killed run left there; ``notice(line)`` is told when an unreadable stored
    program is removed (default: nothing said)."""
    global _folder, _notice
    _folder = folder
    _notice = notice or (lambda line: None)
    if folder is not None:
        remove_stale_temporaries(folder / PROGRAM_FOLDER)


def stored_jit(name: str, fn):
    """``fn`` compiled as ``equinox.filter_jit`` would (arrays traced, the rest static),
    with its traced program kept in the folder: a call with static arguments and array
    shapes seen before, in this process or an earlier one, skips tracing. ``fn`` returns
    plain containers (dicts, lists, tuples) of arrays: a stored program rebuilds those
    only (:func:`jax.export.serialize` keeps no other PyTree).

    The program is keyed by ``name``, the arguments' structure, static values, shapes
    and dtypes, the source of helmetopt and the versions of :data:`LIBRARIES`, so an edit
    to the code or an upgrade traces afresh. Static values whose text does not pin them
    down (an object's address, an abbreviated array) cannot be keyed, and programs with
    host callbacks (Equinox's runtime errors) cannot be exported: those calls take the
    plain ``filter_jit`` path, which the wrapper's ``plain`` attribute is."""
    import equinox as eqx

    plain = eqx.filter_jit(fn)
    loaded = {}  # key -> compiled call of the stored program (None: plain): one executable per process

    @functools.wraps(fn)
    def call(*args):
        if _folder is None:
            return plain(*args)
        import jax

        dynamic, static = eqx.partition(args, eqx.is_array)
        leaves, treedef = jax.tree.flatten(dynamic)
        key = program_key(name, treedef, static, leaves)
        if key is None:
            return plain(*args)
        if key not in loaded:
            loaded[key] = _program(_folder / PROGRAM_FOLDER / key, fn, treedef, static, leaves)
        return plain(*args) if loaded[key] is None else loaded[key](leaves)

    call.plain = plain
    return call


def _program(stem: Path, fn, treedef, static, leaves):
    """The jitted call of the stored program, from ``stem.jaxexport`` (:func:`jax.export.deserialize`)
    or, if absent, unreadable or not the user's, traced now and written there; None where the program
    cannot be exported (``stem.plain`` then records it, so later runs do not try)."""
    import equinox as eqx
    import jax

    program, unexportable = stem.with_suffix(PROGRAM_SUFFIX), stem.with_suffix(".plain")
    if unexportable.exists():
        return None
    exported = _load(program)
    if exported is None:

        def flat(leaves):
            return fn(*eqx.combine(jax.tree.unflatten(treedef, leaves), static))

        try:
            exported = jax.export.export(jax.jit(flat))(leaves)
        except NotImplementedError:  # host callbacks: never exportable
            _write(unexportable, b"")
            return None
        except Exception:  # anything else export refuses: the plain path runs (or raises) as without a folder
            return None
        try:
            payload = bytes(exported.serialize())
            _write(program, _DIGEST(payload).digest() + payload)
        except Exception:  # not serialisable: kept for this process only, the next run traces again
            pass
    if jax.device_count() > 1:
        return jax.jit(exported.call)
    # One sharding for every argument: an array that an earlier computation committed to
    # the device (an output of a compiled call) would otherwise lower, and compile, the
    # program a second time next to the uncommitted arrays of the first call.
    return jax.jit(exported.call, in_shardings=jax.sharding.SingleDeviceSharding(jax.devices()[0]))


def program_key(name: str, treedef, static, leaves) -> str | None:
    import importlib.metadata

    import jax

    statics = repr(jax.tree.leaves(static))
    structure = str(treedef)
    if any(" at 0x" in text or "..." in text for text in (statics, structure)):
        return None
    versions = []
    for library in LIBRARIES:
        try:
            versions.append(f"{library}={importlib.metadata.version(library)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{library}=none")
    shapes = [(leaf.shape, str(leaf.dtype), bool(getattr(leaf, "weak_type", False))) for leaf in leaves]
    text = "\n".join([name, structure, statics, repr(shapes), jax.default_backend(), *versions, _source_digest()])
    return f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:32]}"


@functools.cache
def _source_digest() -> str:
    """A hash of helmetopt's code and data files: what a traced program depends on."""
    package = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(package.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".toml", ".json"):
            h.update(str(path.relative_to(package)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _load(path: Path):
    """The exported program at ``path``, or None: absent, not a regular file the user owns
    (ignored, never deserialised), or unreadable (its digest does not match: removed, so
    the caller traces and writes it afresh, and :data:`_notice` says so)."""
    import jax

    data = read_owned(path)
    if data is None:
        return None
    digest, payload = data[: _DIGEST().digest_size], data[_DIGEST().digest_size :]
    if payload and _DIGEST(payload).digest() == digest:
        try:
            return jax.export.deserialize(bytearray(payload))
        except Exception:  # a program of another JAX's format that the key did not tell apart
            pass
    _remove(path)
    _notice(f"removed an unreadable stored program {path} (a full disk or an interrupted write); traced again")
    return None


def read_owned(path: Path) -> bytes | None:
    """The bytes of ``path`` if it is a regular file owned by this user, else None. Opened
    without following a symbolic link and checked on the open file, so what is checked is
    what is read."""
    import os
    import stat

    try:
        handle = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    with os.fdopen(handle, "rb") as file:
        info = os.fstat(file.fileno())
        if not stat.S_ISREG(info.st_mode) or not owned_by_user(info):
            return None
        try:
            return file.read()
        except OSError:
            return None


def owned_by_user(info) -> bool:
    """Whether the file of ``info`` (an ``os.stat_result``) is this user's (always, where
    the system has no user ids)."""
    import os

    return not hasattr(os, "geteuid") or info.st_uid == os.geteuid()


def _remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


TEMPORARY_SUFFIX = ".tmp"
"""Of the files :func:`_write` writes before renaming them into place."""


def _write(path: Path, data: bytes) -> None:
    """Write ``data`` atomically (a concurrent run reads a whole file or none); a folder
    that cannot be written (or a full disk) costs the next run a trace, not this run its
    result, and leaves no temporary file behind."""
    import os
    import tempfile

    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        handle = tempfile.NamedTemporaryFile(
            dir=path.parent, prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX, delete=False
        )
    except OSError:
        return
    try:
        with handle:
            handle.write(data)
        os.replace(handle.name, path)
    except BaseException as error:  # a full disk, or Ctrl-C between the write and the rename
        _remove(Path(handle.name))
        if not isinstance(error, OSError):
            raise


def write_file(path: Path, data: bytes) -> None:
    """:func:`_write` for the command line's other kept files (its folder private)."""
    _write(path, data)


def remove_stale_temporaries(folder: Path, older_than_s: float = 600.0) -> None:
    """Remove the temporary files of :func:`_write` that a killed run left in ``folder``
    (older than ``older_than_s`` [s]: a younger one may be a concurrent run's)."""
    import os
    import time

    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    cutoff = time.time() - older_than_s
    for entry in entries:
        try:
            if entry.name.endswith(TEMPORARY_SUFFIX) and entry.stat(follow_symlinks=False).st_mtime < cutoff:
                os.unlink(entry.path)
        except OSError:
            pass
