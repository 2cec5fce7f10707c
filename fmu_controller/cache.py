"""The on-disk cache of everything the controller computes once: kernels, gains, propagators.

Files live in ``$FMU_CONTROLLER_CACHE`` or ``~/.cache/fmu_controller``, named
``<prefix>-<key>.npz`` where the key hashes every input the content depends on.
Writes are atomic (readers never see a partial file); a missing, corrupt,
unwritable or full cache only costs the recomputation.

The folder is bounded: after each write, the least recently used entries go until
the ``.npz`` files total at most ``$FMU_CONTROLLER_CACHE_MB`` megabytes (default
:data:`DEFAULT_CACHE_MB`). A read refreshes an entry's modification time, which is
its use. Entries are keyed by the matrices themselves, so a sweep over parameters
writes new ones at every point (about 7 MB per design at 50 observer cells,
``docs/speed.md`` section 6); without the bound they grew without end.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["DEFAULT_CACHE_MB", "user_cache_root", "default_cache_dir", "cache_limit_bytes", "cache_key", "cached_arrays", "trim_cache"]

#: The cache folder's bound in megabytes when ``$FMU_CONTROLLER_CACHE_MB`` is not set.
DEFAULT_CACHE_MB = 512.0


def user_cache_root() -> Path:
    """``~/.cache``, or the temporary folder's when the home cannot be determined.

    A process without ``HOME`` and without a password entry (some containers) makes
    ``Path.home()`` raise; a cache location must not stop an FMU.
    """
    try:
        home = Path.home()
    except RuntimeError:
        home = Path(tempfile.gettempdir())
    return home / ".cache"


def default_cache_dir() -> Path:
    """``$FMU_CONTROLLER_CACHE`` or ``fmu_controller`` in :func:`user_cache_root`."""
    env = os.environ.get("FMU_CONTROLLER_CACHE")
    return Path(env) if env else user_cache_root() / "fmu_controller"


def cache_limit_bytes() -> int:
    """The folder's bound: ``$FMU_CONTROLLER_CACHE_MB`` megabytes, else :data:`DEFAULT_CACHE_MB`.

    A value that is not a non-negative number is ignored (the default applies): the
    environment belongs to the host, and a cache setting must not stop an FMU.
    """
    try:
        mb = float(os.environ.get("FMU_CONTROLLER_CACHE_MB", DEFAULT_CACHE_MB))
    except ValueError:
        mb = DEFAULT_CACHE_MB
    if not (mb >= 0.0 and mb < float("inf")):
        mb = DEFAULT_CACHE_MB
    return int(mb * 1e6)


def trim_cache(cache_dir: str | Path, limit: int) -> list[Path]:
    """Remove the least recently used entries until they total at most ``limit`` bytes.

    Entries are the ``.npz`` files; writes in progress (``.tmp.npz``) are left alone.

    Returns
    -------
    list of pathlib.Path
        The removed files. Files that vanish or cannot be removed meanwhile (another
        process trims too) are skipped.
    """
    entries = []
    for f in Path(cache_dir).glob("*.npz"):
        if f.name.endswith(".tmp.npz"):
            continue  # another process's write in progress
        try:
            st = f.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, st.st_size, f))
    total = sum(size for _, size, _ in entries)
    removed = []
    for _, size, f in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            break
        try:
            f.unlink()
        except OSError:
            continue
        total -= size
        removed.append(f)
    return removed


def cache_key(payload: dict | bytes) -> str:
    """A short hash of a JSON-able description (or raw bytes) of the inputs."""
    data = payload if isinstance(payload, bytes) else json.dumps(payload, sort_keys=True).encode()
    return hashlib.sha256(data).hexdigest()[:32]


def cached_arrays(
    prefix: str,
    key: str,
    compute: Callable[[], dict[str, np.ndarray]],
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
) -> tuple[dict[str, np.ndarray], bool]:
    """Arrays from ``<cache_dir>/<prefix>-<key>.npz``, or ``compute()`` them and store them.

    Returns
    -------
    arrays : dict
    from_cache : bool
    """
    if not use_cache:
        return compute(), False
    path = (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / f"{prefix}-{key}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            _touch(path)
            return arrays, True
        except (OSError, KeyError, ValueError):
            pass  # corrupt or foreign file: recompute and overwrite
    arrays = compute()
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
        trim_cache(path.parent, cache_limit_bytes())
    except OSError:
        # a read-only home or a full disk: work without the cache, and leave no partial
        # file behind (a full disk would otherwise keep every failed write)
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
    return arrays, False


def _touch(path: Path) -> None:
    """Record a use of ``path`` (its modification time, which trim_cache orders by)."""
    try:
        os.utime(path)
    except OSError:
        pass  # a read-only cache: its entries' order stays as written
