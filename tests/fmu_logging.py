"""One fmpy logger for every FMU instance of a test process, kept alive, messages by instance name.

fmpy's native logger proxy calls the last registered Python logger for every instance in
the process (``docs/fmi_hardening.md``), and a freed logger crashes the next message. So
the tests share this one: :func:`callbacks` registers it and returns the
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


_LOGGER = fmi2CallbackLoggerTYPE(_logger)      # kept alive for the process
_MEMORY: list = []


def callbacks() -> fmi2CallbackFunctions:
    """The shared callbacks, (re-)registered as fmpy's current logger.

    Registered on every call: another logger registered since (``cosim.master`` arms its
    own) would otherwise receive this one's messages. ``addLoggerProxy`` replaces the
    struct's logger by the native proxy, so the Python logger is put back first.
    """
    from fmpy import calloc, free
    from fmpy.logging import addLoggerProxy

    if not _MEMORY:   # once: an FMU may keep these function pointers
        _MEMORY.extend([fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free)])
        CALLBACKS.allocateMemory, CALLBACKS.freeMemory = _MEMORY
    CALLBACKS.logger = _LOGGER
    addLoggerProxy(byref(CALLBACKS))
    return CALLBACKS
