"""One BLAS thread for the models' numerics, in the calling thread only.

Two reasons, both measured (``docs/speed.md``, section 3):

- speed: the products are small (a few hundred unknowns); with two OpenBLAS threads a
  plate step cost 97 us on a quiet machine and 327 us with the other core busy, against
  65 and 86 us with one;
- reproducibility: a multi-threaded product sums in another order, so results depended
  on the host's thread settings (a dask LocalCluster started in the host process, which
  sets ``OPENBLAS_NUM_THREADS=1``, changed the FMUs' outputs by 1e-14); with one thread
  the FMUs compute the same numbers in every host.

The setting is thread-local (``openblas_set_num_threads_local``) and restored on exit,
so the host's other threads and its own later calls are left alone.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
import sys
from typing import Iterator

__all__ = ["blas_single", "single_threaded_blas"]

_BLAS_SETTERS: "list | None" = None


def _openblas_thread_setters() -> list:
    """``openblas_set_num_threads_local`` of every OpenBLAS loaded in this process.

    numpy and scipy wheels each carry their own OpenBLAS. Linux only (reads
    /proc/self/maps once); elsewhere, or for another BLAS, the list is empty.
    """
    global _BLAS_SETTERS
    if _BLAS_SETTERS is None:
        _BLAS_SETTERS = _find_openblas_thread_setters()
    return _BLAS_SETTERS


def _find_openblas_thread_setters() -> list:
    if not sys.platform.startswith("linux"):
        return []
    setters = []
    try:
        with open("/proc/self/maps") as fh:
            paths = {ln.split()[-1] for ln in fh if "openblas" in ln and ".so" in ln}
        for path in sorted(paths):
            lib = ctypes.CDLL(path)
            fn = getattr(lib, "openblas_set_num_threads_local", None)
            if fn is not None:
                fn.restype = ctypes.c_int
                fn.argtypes = [ctypes.c_int]
                setters.append(fn)
    except OSError:
        return []
    return setters


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with one BLAS thread in the calling thread only.

    The blocks are small (a few hundred unknowns): multi-threaded OpenBLAS gains
    nothing there and, on a loaded 2-core machine, was measured 10x slower for
    the set-up and up to 300x slower for a step (threads waiting for a busy
    core). The thread-local setting leaves the host's other threads alone.
    """
    setters = _openblas_thread_setters()
    old = [fn(1) for fn in setters]
    try:
        yield
    finally:
        for fn, n in zip(setters, old):
            fn(max(int(n), 1))


def blas_single(method):
    """Decorator: run ``method`` with one BLAS thread in the calling thread (as
    :func:`single_threaded_blas`, without a generator: it wraps every step)."""

    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        setters = _BLAS_SETTERS if _BLAS_SETTERS is not None else _openblas_thread_setters()
        if not setters:
            return method(*args, **kwargs)
        old = [fn(1) for fn in setters]
        try:
            return method(*args, **kwargs)
        finally:
            for fn, n in zip(setters, old):
                if n != 1:
                    fn(max(int(n), 1))

    return wrapper
