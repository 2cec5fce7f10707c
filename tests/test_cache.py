"""The controller's on-disk cache (:mod:`fmu_controller.cache`) on a disk that fails."""
from __future__ import annotations

import errno
import os

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from fmu_controller import cache


def _full_disk_savez(path, **arrays):
    with open(path, "wb") as fh:  # what a full disk leaves: the first bytes of the file
        fh.write(b"PK\x03\x04")
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_failed_write_returns_the_arrays_and_leaves_no_partial_file(tmp_path, monkeypatch):
    monkeypatch.setattr(cache.np, "savez", _full_disk_savez)
    arrays, from_cache = cache.cached_arrays("kern", "k1", lambda: {"a": np.arange(3.0)}, cache_dir=tmp_path)
    assert not from_cache
    assert_array_equal(arrays["a"], np.arange(3.0))
    assert list(tmp_path.iterdir()) == []


def test_a_written_entry_is_read_back(tmp_path):
    first, hit1 = cache.cached_arrays("kern", "k2", lambda: {"a": np.eye(2)}, cache_dir=tmp_path)
    second, hit2 = cache.cached_arrays("kern", "k2", lambda: {"a": np.zeros(2)}, cache_dir=tmp_path)
    assert (hit1, hit2) == (False, True)
    assert_array_equal(second["a"], np.eye(2))
    assert [p.name for p in tmp_path.iterdir()] == ["kern-k2.npz"]


def _entry(folder, name: str, size: int, mtime: float):
    path = folder / f"{name}.npz"
    path.write_bytes(b"\0" * size)
    os.utime(path, (mtime, mtime))
    return path


def test_trim_removes_the_least_recently_used_first_and_keeps_writes_in_progress(tmp_path):
    old, mid, new = (_entry(tmp_path, n, 400, t) for n, t in (("a-old", 1.0), ("b-mid", 2.0), ("c-new", 3.0)))
    busy = _entry(tmp_path, "d.123.tmp", 10_000, 0.5)
    assert cache.trim_cache(tmp_path, 900) == [old]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mid.name, new.name, busy.name])
    assert cache.trim_cache(tmp_path, 800) == []


def test_a_read_is_a_use_and_the_bound_holds_after_each_write(tmp_path, monkeypatch):
    monkeypatch.setenv("FMU_CONTROLLER_CACHE_MB", str(2.5e-3))  # 2500 bytes: two entries of 800 doubles
    make = lambda: {"a": np.zeros(100)}  # noqa: E731
    cache.cached_arrays("p", "first", make, cache_dir=tmp_path)
    cache.cached_arrays("p", "second", make, cache_dir=tmp_path)
    first = tmp_path / "p-first.npz"
    os.utime(first, (1.0, 1.0))
    os.utime(tmp_path / "p-second.npz", (2.0, 2.0))
    assert cache.cached_arrays("p", "first", make, cache_dir=tmp_path)[1]  # a hit refreshes "first"
    cache.cached_arrays("p", "third", make, cache_dir=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p-first.npz", "p-third.npz"]


@pytest.mark.parametrize("value", ["lots", "-1", "inf", "nan"])
def test_a_bad_bound_in_the_environment_is_the_default(monkeypatch, value):
    monkeypatch.setenv("FMU_CONTROLLER_CACHE_MB", value)
    assert cache.cache_limit_bytes() == int(cache.DEFAULT_CACHE_MB * 1e6)


def test_the_cache_root_is_the_temporary_folder_without_a_home(monkeypatch, tmp_path):
    def no_home():
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(cache.Path, "home", staticmethod(no_home))
    monkeypatch.setattr(cache.tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.delenv("FMU_CONTROLLER_CACHE", raising=False)
    assert cache.user_cache_root() == tmp_path / ".cache"
    assert cache.default_cache_dir() == tmp_path / ".cache" / "fmu_controller"
