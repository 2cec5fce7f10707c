"""One fmpy logger for every FMU instance of a test process, kept alive, messages by instance name.

fmpy's native logger proxy calls the last registered Python logger for every instance in
the process (``docs/fmi_hardening.md``), and a freed logger crashes the next message. So
the tests share this one: :func:`callbacks` registers it (idempotently) and returns the
callback structure to pass to ``FMU2Slave.instantiate(callbacks=...)``; :data:`LOG` maps
an instance name to its ``(status, message)`` pairs.
"""
from __future__ import annotations

from ctypes import byref

from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

__all__ = ["LOG", "CALLBACKS", "callbacks"]

LOG: dict[str, list[tuple[int, str]]] = {}
CALLBACKS = fmi2CallbackFunctions()


def _logger(env, instance, status, category, message):  # noqa: ANN001 - C callback
    LOG.setdefault(instance.decode(), []).append((int(status), message.decode(errors="replace")))


CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)
_registered = False


def callbacks() -> fmi2CallbackFunctions:
    """The shared callbacks, registered with fmpy's logger proxy on first use."""
    global _registered
    if not _registered:
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(CALLBACKS))
        _registered = True
    return CALLBACKS
