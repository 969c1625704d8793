"""JAX's persistent compilation cache for the command line.

A repeat command loads its compiled simulations from disk instead of compiling them
again. The folder is ``$HELMETOPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/helmetopt/jax``,
else ``~/.cache/helmetopt/jax``; ``--no-cache`` (or ``HELMETOPT_NO_CACHE=1``) skips it.
Traced programs are kept beside it (:mod:`helmetopt._programs`), so a repeat call
skips tracing too where a command's simulation goes through :func:`cached_jit` or the
optimisation step's :func:`helmetopt.optimize.loop.evaluate_merit`.
The folder is not trimmed (JAX's size limit needs the ``filelock`` package): delete it
to reclaim the space.

What JAX loads from the folder runs as machine code, so the folder is the user's own:
created private (mode 0o700), a folder of another user is not used, one the user owns
but others may write is made private, and a file in it that the user does not own is
removed before JAX can read it (the program store ignores such files too). Entries a
full disk or a killed run left broken (zero bytes, or a read JAX reports as failed) are
removed and compiled again once; each process says so in at most one line on stderr,
in place of JAX's raw warnings.
"""

import os
import re
import sys
import types
import warnings
from pathlib import Path

from .. import _programs

CACHE_DIR_ENV = "HELMETOPT_CACHE_DIR"
NO_CACHE_ENV = "HELMETOPT_NO_CACHE"
MIN_COMPILE_TIME_S = 0.0
"""Every compilation is written: a run also compiles a dozen small array operations
(about 50 ms each), which a cache read serves in a few milliseconds."""

_active: Path | None = None


def cache_dir() -> Path:
    """The folder the cache uses (created, private, by :func:`enable`)."""
    if os.environ.get(CACHE_DIR_ENV):
        return Path(os.environ[CACHE_DIR_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "helmetopt" / "jax"


def disabled_by_environment() -> bool:
    return os.environ.get(NO_CACHE_ENV, "").lower() in ("1", "true", "yes", "on")


def enable() -> Path | None:
    """Point JAX's persistent compilation cache at :func:`cache_dir` (once per process;
    a folder the user set through JAX's own ``JAX_COMPILATION_CACHE_DIR`` wins), after
    :func:`prepare_folder` has made it safe; None (and one line) if it cannot be."""
    global _active
    if _active is None:
        import jax

        folder = Path(jax.config.jax_compilation_cache_dir or cache_dir())
        problem = prepare_folder(folder)
        if problem is not None:
            notice(f"{problem}: running without the compilation cache")
            jax.config.update("jax_compilation_cache_dir", None)  # also a folder JAX's own variable named
            return None
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
        _active = folder
        _programs.set_folder(_active, notice)
        _filter_jax_cache_warnings()
    return _active


_noticed = False


def notice(line: str) -> None:
    """``line`` on stderr, the first time in this process only: a cache fault costs a
    compile, and one line says why (the fault is repaired, so the next run is silent)."""
    global _noticed
    if not _noticed:
        _noticed = True
        sys.stderr.write(f"helmetopt: {line}\n")
        sys.stderr.flush()


def prepare_folder(folder: Path) -> str | None:
    """Make ``folder`` fit for a compilation cache: create it (and missing parents)
    private to the user, make a folder of the user's that others may write private, and
    remove from it what JAX must not load (files of another user, links, zero-byte
    entries). Returns what makes it unusable (another user's folder, or one that cannot
    be created), or None."""
    try:
        _make_private(folder)
        info = folder.stat(follow_symlinks=False)
    except OSError as error:
        return f"cannot create the cache folder {folder} ({error.strerror or error})"
    if not _programs.owned_by_user(info):
        return f"the cache folder {folder} belongs to another user (uid {info.st_uid}); set ${CACHE_DIR_ENV}"
    if info.st_mode & 0o022:
        try:
            folder.chmod(0o700)
        except OSError as error:
            return f"the cache folder {folder} is writable by others and cannot be made private ({error.strerror})"
    removed = _remove_unloadable(folder)
    if removed:
        notice(f"removed {removed} broken or foreign entries from the compilation cache {folder}; compiling them again")
    return None


def _make_private(folder: Path) -> None:
    """``mkdir -p -m 700``: every folder this creates is private (``Path.mkdir``'s
    ``parents`` would give the parents the umask's mode)."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for path in reversed(missing):
        path.mkdir(mode=0o700, exist_ok=True)


EMPTY_ENTRY_AGE_S = 60.0
"""A zero-byte entry younger than this may be one another process is writing (JAX
writes in place): left alone."""


def _remove_unloadable(folder: Path) -> int:
    """Remove what JAX could load from ``folder`` but must not: entries of another user,
    symbolic links (JAX follows them), and zero-byte entries (a full disk's; JAX warns
    on every read and never rewrites them). One ``scandir``: milliseconds for thousands
    of entries."""
    import time

    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    settled = time.time() - EMPTY_ENTRY_AGE_S
    for entry in entries:
        try:
            info = entry.stat(follow_symlinks=False)
            if entry.is_dir(follow_symlinks=False):
                continue
            empty = info.st_size == 0 and entry.name.endswith("-cache") and info.st_mtime < settled
            if entry.is_symlink() or not _programs.owned_by_user(info) or empty:
                os.unlink(entry.path)
                removed += 1
        except OSError:
            pass
    return removed


_JAX_CACHE_FAULT = re.compile(r"Error (reading|writing) persistent compilation cache entry for '([^']+)': (.*)", re.S)
"""JAX's warning when a cache entry cannot be read or written (``jax._src.compiler``)."""


def _filter_jax_cache_warnings() -> None:
    """JAX's cache warnings become one :func:`notice` line, and an entry it could not
    read is removed so that this compile writes it afresh (JAX never replaces an
    existing entry); every other warning is shown as before."""
    shown = warnings.showwarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        fault = _JAX_CACHE_FAULT.match(str(message))
        if fault is None:
            return shown(message, category, filename, lineno, file, line)
        cache_fault(*fault.groups())

    warnings.showwarning = showwarning


def cache_fault(action: str, name: str, detail: str) -> None:
    """Handle JAX's report that it could not ``action`` ("reading" or "writing") the
    entry of ``name`` (a cache key, or the compiled module's name, whose entries are
    ``{name}-{hash}-cache``)."""
    import glob

    reason = detail.strip().splitlines()[0] if detail.strip() else "unknown error"
    if action == "writing":
        notice(f"cannot write the compilation cache {_active} ({reason}); this run's compilations are not kept")
        return
    entries = [_active / f"{name}-cache"] if (_active / f"{name}-cache").exists() else []
    entries = entries or [Path(p) for p in glob.glob(str(_active / f"{glob.escape(name)}-*-cache"))]
    for entry in entries:
        for path in (entry, entry.with_name(entry.name.removesuffix("-cache") + "-atime")):
            try:
                path.unlink(missing_ok=True)
            except OSError:
                pass
    notice(f"removed an unreadable entry of the compilation cache {_active} ({reason}); compiling it again")


def active() -> bool:
    """Whether this process has the persistent cache on."""
    return _active is not None


def active_folder() -> Path | None:
    """The folder the persistent cache uses in this process (None: off)."""
    return _active


def compiled_before(key: str) -> bool:
    """Whether a run that compiles ``key`` (a name of what is compiled) finished with the
    cache on, for this helmetopt and JAX: a cache miss is then unlikely."""
    return _active is not None and _stamp(key).exists()


def remember_compiled(key: str) -> None:
    if _active is not None:
        stamp = _stamp(key)
        try:
            stamp.parent.mkdir(mode=0o700, exist_ok=True)
            stamp.touch()
        except OSError:  # a read-only cache costs a message, not the result
            pass


def _stamp(key: str) -> Path:
    import jax

    from .. import __version__

    return _active / "helmetopt-compiled" / f"{key}-helmetopt{__version__}-jax{jax.__version__}"


def cached_jit(name: str, fn):
    """:func:`helmetopt._programs.stored_jit` for a ``fn`` that returns a dict of arrays;
    the call returns a namespace with those names as attributes."""
    stored = _programs.stored_jit(name, fn)

    def call(*args):
        return types.SimpleNamespace(**stored(*args))

    return call


def fields(module) -> dict:
    """A dataclass's (an Equinox module's) fields by name: what a function given to
    :func:`cached_jit` returns."""
    import dataclasses

    return {field.name: getattr(module, field.name) for field in dataclasses.fields(module)}
