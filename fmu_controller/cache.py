"""The on-disk cache of everything the controller computes once: kernels, gains, propagators.

Files live in ``$FMU_CONTROLLER_CACHE`` or ``~/.cache/fmu_controller``, named
``<prefix>-<key>.npz`` where the key hashes every input the content depends on.
Writes are atomic (readers never see a partial file); a missing, corrupt or
unwritable cache only costs the recomputation.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["default_cache_dir", "cache_key", "cached_arrays"]


def default_cache_dir() -> Path:
    """``$FMU_CONTROLLER_CACHE`` or ``~/.cache/fmu_controller``."""
    env = os.environ.get("FMU_CONTROLLER_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "fmu_controller"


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
                return {k: z[k] for k in z.files}, True
        except (OSError, KeyError, ValueError):
            pass  # corrupt or foreign file: recompute and overwrite
    arrays = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home: work without the cache
    return arrays, False
