"""``helmetopt._programs``: traced programs kept on disk, one compile per process."""

import logging

import equinox as eqx
import jax
import jax.numpy as jnp
import pytest

from helmetopt import _programs


@pytest.fixture
def folder(monkeypatch, tmp_path):
    monkeypatch.setattr(_programs, "_folder", tmp_path)
    return tmp_path


def test_a_committed_argument_reuses_the_compiled_program(folder, caplog):
    """An output of a compiled call (committed to the device) in place of a fresh
    array must not compile the stored program again: the optimisation loop passes
    such arrays where its calibration passed fresh ones."""
    call = _programs.stored_jit("unit-commit", lambda x, y: {"z": jnp.sin(x) * y})
    x = jnp.linspace(0.0, 1.0, 4)
    with jax.log_compiles(), caplog.at_level(logging.WARNING):
        first = call(x, jnp.ones(4))["z"]
        committed = first * 0.0 + 1.0
        assert committed.committed
        again = call(x, committed)["z"]
    compiles = [r for r in caplog.records if "Compiling jit(call)" in r.getMessage()]
    assert len(compiles) == 1 and jnp.allclose(first, again)


def test_a_program_with_a_host_callback_takes_the_plain_path_and_says_so_on_disk(folder, monkeypatch):
    def checked(x):
        return {"y": eqx.error_if(x, x < 0, "negative")}

    x = jnp.ones(3)
    assert jnp.array_equal(_programs.stored_jit("unit-callback", checked)(x)["y"], x)
    (marker,) = (folder / "helmetopt-programs").iterdir()
    assert marker.suffix == ".plain"

    def no_export(*args, **kwargs):
        raise AssertionError("a later process must not try to export it again")

    monkeypatch.setattr(jax.export, "export", no_export)
    assert jnp.array_equal(_programs.stored_jit("unit-callback", checked)(x + 1)["y"], x + 1)


def _traced_sine(traces):
    def fn(x):
        traces.append(1)  # Python runs while JAX traces only
        return {"y": jnp.sin(x)}

    return fn


def _stored_file(folder):
    (path,) = (folder / _programs.PROGRAM_FOLDER).glob(f"*{_programs.PROGRAM_SUFFIX}")
    return path


def test_a_stored_program_is_data_and_another_user_s_file_is_never_read(folder, monkeypatch):
    """The store keeps ``jax.export``'s serialisation (no pickle): a fresh wrapper (the next
    process) loads it without tracing; the same file owned by another user is ignored
    (traced afresh, never deserialised) and then replaced by the user's own."""
    import os

    traces = []
    x = jnp.linspace(0.0, 1.0, 4)
    _programs.stored_jit("unit-owner", _traced_sine(traces))(x)
    stored = _stored_file(folder)
    assert stored.read_bytes()[32:] and b"pickle" not in stored.read_bytes()
    assert jnp.allclose(_programs.stored_jit("unit-owner", _traced_sine(traces))(x)["y"], jnp.sin(x))
    assert len(traces) == 1
    os.chown(stored, 12345, 12345)  # the suite runs as root here; as a user this is another user's plant

    def no_deserialize(*args):
        raise AssertionError("another user's file must not be deserialised")

    monkeypatch.setattr(jax.export, "deserialize", no_deserialize)
    assert jnp.allclose(_programs.stored_jit("unit-owner", _traced_sine(traces))(x)["y"], jnp.sin(x))
    assert len(traces) == 2 and stored.stat().st_uid == os.geteuid()


@pytest.mark.parametrize("damage", ["empty", "truncated", "flipped"])
def test_a_broken_stored_program_is_removed_and_traced_again_once_with_one_line(folder, monkeypatch, damage):
    lines = []
    monkeypatch.setattr(_programs, "_notice", lines.append)
    traces = []
    x = jnp.linspace(0.0, 1.0, 3)
    _programs.stored_jit("unit-broken", _traced_sine(traces))(x)
    stored = _stored_file(folder)
    data = stored.read_bytes()
    broken = {"empty": b"", "truncated": data[: len(data) // 2], "flipped": data[:-1] + bytes([data[-1] ^ 1])}
    stored.write_bytes(broken[damage])
    assert jnp.allclose(_programs.stored_jit("unit-broken", _traced_sine(traces))(x)["y"], jnp.sin(x))
    assert len(traces) == 2 and len(lines) == 1 and "unreadable stored program" in lines[0]
    assert stored.stat().st_size > 32  # written afresh: the next process loads it silently (below)
    assert jnp.allclose(_programs.stored_jit("unit-broken", _traced_sine(traces))(x)["y"], jnp.sin(x))
    assert len(traces) == 2 and len(lines) == 1


def test_a_failed_write_leaves_no_temporary_file_and_stale_ones_are_removed(folder, monkeypatch):
    import os
    import time

    target = folder / _programs.PROGRAM_FOLDER / "unit.jaxexport"

    def full_disk(*args):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as patched:
        patched.setattr(os, "replace", full_disk)
        _programs._write(target, b"data")
    assert list(target.parent.iterdir()) == []
    stale, fresh = target.parent / f".a{_programs.TEMPORARY_SUFFIX}", target.parent / f".b{_programs.TEMPORARY_SUFFIX}"
    stale.write_bytes(b"left by a killed run")
    fresh.write_bytes(b"a concurrent run's")
    os.utime(stale, (time.time() - 3600, time.time() - 3600))
    _programs.set_folder(folder)
    try:
        assert sorted(target.parent.iterdir()) == [fresh]
    finally:
        _programs.set_folder(None)


def test_the_cache_folder_is_private_and_holds_only_the_user_s_loadable_entries(tmp_path, capsys, monkeypatch):
    import os

    from helmetopt.cli import _cache

    folder = tmp_path / "new" / "helmetopt" / "jax"
    assert _cache.prepare_folder(folder) is None
    assert all((p.stat().st_mode & 0o777) == 0o700 for p in (folder, folder.parent, folder.parent.parent))
    good, empty, foreign = (folder / f"{name}-cache" for name in ("jit_a-1", "jit_b-2", "jit_c-3"))
    good.write_bytes(b"entry")
    empty.write_bytes(b"")  # what a full disk leaves: JAX warns on every read and never rewrites it
    os.utime(empty, (1.0e9, 1.0e9))  # not one another process is writing now
    foreign.write_bytes(b"planted")
    os.chown(foreign, 12345, 12345)
    (folder / "jit_d-4-cache").symlink_to(good)
    folder.chmod(0o777)
    monkeypatch.setattr(_cache, "_noticed", False)  # one line per process: this test's own
    assert _cache.prepare_folder(folder) is None
    assert sorted(p.name for p in folder.iterdir()) == [good.name] and (folder.stat().st_mode & 0o777) == 0o700
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "removed 3 broken or foreign entries" in err[0]
    os.chown(folder, 12345, 12345)
    assert "belongs to another user" in _cache.prepare_folder(folder)


@pytest.mark.slow
def test_broken_jax_cache_entries_cost_one_line_and_one_compile(tmp_path):
    """Three fresh processes on one cache: the first fills it; the second finds every
    entry broken (half of them empty, as a full disk leaves them, half truncated) and
    says so in one line instead of JAX's warnings; the third, on the repaired cache, is silent."""
    import os
    import subprocess
    import sys

    script = (
        "from helmetopt.cli import _cache; _cache.enable(); import jax, jax.numpy as jnp; "
        "print(float(jax.jit(lambda x: jnp.sin(x) * 3.0)(jnp.arange(4.0)).sum()))"
    )
    env = {**os.environ, "HELMETOPT_CACHE_DIR": str(tmp_path), "HELMETOPT_NO_CACHE": "0", "JAX_PLATFORMS": "cpu"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)

    def run():
        result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stderr
        return result.stdout, result.stderr.splitlines()

    first, err = run()
    assert err == []
    entries = sorted(tmp_path.glob("*-cache"))
    assert len(entries) >= 2
    for k, entry in enumerate(entries):
        entry.write_bytes(b"" if k % 2 else entry.read_bytes()[:100])
        os.utime(entry, (1.0e9, 1.0e9))  # left by an earlier run, not one another process is writing
    again, err = run()
    assert again == first and len(err) == 1 and err[0].startswith("helmetopt: removed "), err
    third, err = run()
    assert third == first and err == []
    assert all(entry.stat().st_size > 100 for entry in tmp_path.glob("*-cache"))
