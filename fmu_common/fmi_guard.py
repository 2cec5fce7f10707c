"""Host-facing guard of the pythonfmu slaves: refusals become statuses, not fatal errors.

pythonfmu 0.7 answers every Python exception that leaves a slave method with
``fmi2Fatal`` and releases the instance's Python objects, which
``fmi2FreeInstance`` then releases a second time (``docs/fmi_hardening.md``,
"pythonfmu 0.7"). A call that returns normally is ``fmi2OK`` (``do_step``
returning False is ``fmi2Discard``). The FMUs' entry library, the shim
``shim/fmi2_shim.c``, adds a status channel: the status of a call is the worst
status of the messages the slave logged during it. So :func:`guarded` makes a
slave

- check every call against the FMI state machine, the value references and
  their types, causality, variability and the limits the slave declares;
- turn a refusal (a :class:`HostError`, or one of the errors host data cause in
  the cores: ``ValueError``, ``TypeError``, ``ArithmeticError``, ``LookupError``
  and the slave's own ``host_errors``) into a logged message with status
  ``fmi2Error`` (or the status the :class:`HostError` carries) and a normal
  return, which leaves the instance as it was;
- let any other exception (a broken invariant) through as ``fmi2Fatal``,
  after pinning the objects pythonfmu releases twice, so that
  ``fmi2FreeInstance`` cannot crash;
- hold no reference cycle: the variables' getter and setter closures refer to
  the slave through a weak proxy, so a freed instance goes away by reference
  counting, without the cyclic collector (``docs/fmi_hardening.md``, "Leak").

Without the shim (an FMU built on a machine without a C compiler, which
``build_fmus.py`` reports) a logged refusal would be reported as ``fmi2OK``,
so there the guard raises as before (``fmi2Fatal``), except in ``do_step``
(``fmi2Discard``). The entry is read from ``resources/build_info.json``.
"""
from __future__ import annotations

import functools
import json
import math
import sys
import threading
import types
import weakref
from pathlib import Path
from typing import Any, Callable

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from fmu_common import state_bytes
from fmu_common.host_steps import within_limit

__all__ = ["HostError", "guarded", "last_caller", "refuse_static", "status_channel", "vr_index"]

INSTANTIATED, INITIALIZATION, STEP, TERMINATED = "instantiated", "initialization", "step", "terminated"
_TYPES = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}
_DEFAULTS = {"real": 0.0, "integer": 0, "boolean": False, "string": ""}
_INT32 = (-(2**31), 2**31 - 1)

#: Objects pythonfmu releases once more than it owns after an exception (and the
#: slave modules' dicts, see :func:`_keep_module_dict`): kept alive for the process.
_PINNED: list[Any] = []
#: The latest guarded instance per OS thread (threading.get_ident). Not threading.local: a
#: host thread that is not Python gets a new Python thread state (and a new threading.local)
#: for every call, as pythonfmu's PyGILState_Ensure/Release create and drop it.
_CALLERS: dict[int, Any] = {}
_CHANNEL: dict[str, bool] = {}


class HostError(Exception):
    """A call or value of the host that the FMU refuses (not a fault of the FMU).

    Parameters
    ----------
    message : str
        Names what was refused and why.
    status : Fmi2Status
        ``Fmi2Status.error`` (default) or ``Fmi2Status.discard``.
    """

    def __init__(self, message: str, status: Fmi2Status = Fmi2Status.error) -> None:
        super().__init__(message)
        self.status = status


def status_channel(slave: Any) -> bool:
    """True when the FMU's entry library turns logged statuses into call statuses (the shim)."""
    res = getattr(slave, "resources", None)
    if not res:
        return False
    if res not in _CHANNEL:
        try:
            info = json.loads((Path(res) / "build_info.json").read_text())
            platform = "linux64" if sys.platform.startswith("linux") else "win64"
            _CHANNEL[res] = info.get("entry", {}).get(platform) == "shim"
        except (OSError, ValueError, AttributeError):
            _CHANNEL[res] = False
    return _CHANNEL[res]


def last_caller() -> Any:
    """The slave instance of the latest guarded call on this thread, or None.

    pythonfmu calls ``_fmu_state_from_bytes`` on the class, without the instance;
    the shim makes an empty ``fmi2SetString`` on the instance just before, so this is
    the instance being deserialized into.
    """
    ref = _CALLERS.get(threading.get_ident())
    return None if ref is None else ref()


# --------------------------------------------------------------------------- prechecks
def _phase(slave: Any) -> str:
    return slave.__dict__.get("_fmi_phase", INSTANTIATED)


def _require(slave: Any, call: str, *phases: str) -> None:
    if _phase(slave) not in phases:
        raise HostError(f"{call} is not allowed now (instance is {_phase(slave)}; allowed when "
                        f"{' or '.join(phases)})")


def _finite(call: str, **values: float | None) -> None:
    for name, v in values.items():
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise HostError(f"{call}: {name} = {v!r} must be finite")


_CODES = {"real": 0, "integer": 1, "boolean": 2, "string": 3}
_INPUT, _FIXED, _TUNABLE, _NOT_SETTABLE = range(4)


def _table(slave: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per value reference: type code and settability, built once per instance (vectorized checks:
    a 333-value fmi2SetReal would otherwise cost more in the guard than in the slave)."""
    table = slave.__dict__.get("_fmi_table")
    if table is None or len(table[0]) != len(slave.vars):
        types = np.full(len(slave.vars), -1)
        settable = np.full(len(slave.vars), _NOT_SETTABLE)
        for vr, var in slave.vars.items():
            types[vr] = next((c for k, c in _CODES.items() if isinstance(var, _TYPES[k])), -1)
            if var.causality == Fmi2Causality.input:
                settable[vr] = _INPUT
            elif var.causality == Fmi2Causality.parameter and var.variability != Fmi2Variability.constant:
                settable[vr] = _FIXED if var.variability == Fmi2Variability.fixed else _TUNABLE
        table = slave.__dict__["_fmi_table"] = (types, settable)
    return table


def _variables(slave: Any, kind: str, v: np.ndarray) -> np.ndarray:
    """``v`` (the int array of :func:`vr_index`) if every reference exists and has type ``kind``."""
    types, _ = _table(slave)
    if v.size == 0:
        return v
    out = (v < 0) | (v >= types.size)
    if out.any():
        raise HostError(f"value reference {int(v[out][0])} does not exist (0..{types.size - 1})")
    wrong = types[v] != _CODES[kind]
    if wrong.any():
        vr = int(v[wrong][0])
        raise HostError(f"value reference {vr} ({slave.vars[vr].name}) is not of type {kind.capitalize()}")
    return v


def _check_set(slave: Any, kind: str, v: np.ndarray, values: Any) -> None:
    v = _variables(slave, kind, v)
    values = list(values)
    if len(values) != v.size:
        raise HostError(f"{len(values)} values for {v.size} value references")
    _, settable = _table(slave)
    rows = np.flatnonzero(settable[v] != _INPUT)  # inputs are always settable: the common case is free
    limits = getattr(slave, "HOST_LIMITS", {})
    for i in rows:
        var, value, how = slave.vars[int(v[i])], values[i], settable[v[i]]
        if how == _NOT_SETTABLE:
            raise HostError(f"{var.name} ({var.causality.name}) cannot be set")
        if how == _FIXED and _phase(slave) not in (INSTANTIATED, INITIALIZATION):
            raise HostError(f"{var.name} is a fixed parameter: it cannot be set after initialization")
        lo, hi = limits.get(var.name, _INT32 if kind == "integer" else (None, None))
        if kind in ("real", "integer") and ((lo is not None and not value >= lo) or (hi is not None and not value <= hi)):
            raise HostError(f"{var.name} = {value!r} is outside [{lo}, {hi}]")


# --------------------------------------------------------------------------- wrapping
def _refuse(slave: Any, call: str, exc: BaseException, fallback: Any, soft: bool) -> Any:
    status = exc.status if isinstance(exc, HostError) else Fmi2Status.error
    slave.log(f"{call} refused: {exc}", status)
    if soft or status_channel(slave):
        return fallback
    _pin(slave)
    raise exc


def _pin(slave: Any) -> None:
    # handle_py_exception releases pClass_, pInstance_ and pMessages_, and the
    # instance's destructor releases them again: one extra reference each.
    _PINNED.extend([slave, type(slave), slave.log_queue])


def _entry(method: Callable, call: str, check: Callable | None, fallback: Callable[..., Any],
           errors: tuple, after: str | None = None, soft: bool = False) -> Callable:
    @functools.wraps(method)
    def wrapper(self, *args):
        if not isinstance(self, weakref.ProxyTypes):  # a getter calling through the weak proxy
            _CALLERS[threading.get_ident()] = weakref.ref(self)
        try:
            if check is not None:
                check(self, *args)
            result = method(self, *args)
        except errors as exc:
            return _refuse(self, call, exc, fallback(*args), soft)
        except BaseException:
            _pin(self)
            raise
        if after is not None:
            self.__dict__["_fmi_phase"] = after
        if call.startswith("fmi2Get") and args and not (isinstance(result, list) and len(result) == len(args[0])):
            # pythonfmu reads exactly nvr items of a list: anything else is read out of bounds
            _pin(self)
            raise RuntimeError(f"{call} of {len(args[0])} values returned {type(result).__name__} "
                               f"of {len(result) if hasattr(result, '__len__') else '?'}")
        return result

    return wrapper


def _weaken(slave: Any) -> None:
    """Replace the strong references to ``slave`` in its variables' accessors by a weak proxy,
    and those to the variable itself (pythonfmu's default accessors close over it) by another."""
    proxy = weakref.proxy(slave)
    for var in slave.vars.values():
        weak = {id(slave): proxy, id(var): weakref.proxy(var)}
        for attr in ("getter", "setter"):
            fn = getattr(var, attr)
            if isinstance(fn, types.MethodType) and fn.__self__ is slave:
                setattr(var, attr, types.MethodType(fn.__func__, proxy))
            elif isinstance(fn, types.FunctionType) and fn.__closure__:
                cells = tuple(types.CellType(weak[id(c.cell_contents)])
                              if c.cell_contents is slave or c.cell_contents is var else c for c in fn.__closure__)
                if any(a is not b for a, b in zip(cells, fn.__closure__)):
                    new = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, cells)
                    new.__kwdefaults__ = fn.__kwdefaults__
                    setattr(var, attr, new)


def _keep_module_dict(cls: type) -> None:
    # pythonfmu 0.7's findClass releases the borrowed dict of the slave module once
    # per fmi2Instantiate; one reference per construction keeps the count >= what
    # is owned (docs/fmi_hardening.md, "Crash at exit"). The shim's library
    # (shim/fmi2_python.c) imports the module once and releases nothing it borrowed.
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _PINNED.append(module.__dict__)


def guarded(host_errors: tuple[type[BaseException], ...] = ()) -> Callable[[type], type]:
    """Class decorator: guard the FMI entry points of a pythonfmu slave class.

    Parameters
    ----------
    host_errors : tuple of exception types
        Errors of the slave's core that host data cause, besides ``ValueError``,
        ``TypeError``, ``ArithmeticError``, ``LookupError`` and :class:`HostError`.

    Returns
    -------
    callable
        The decorator; it returns the class itself, changed in place.
    """
    errors = (HostError, ValueError, TypeError, ArithmeticError, LookupError) + tuple(host_errors)

    def decorate(cls: type) -> type:
        # pythonfmu 0.7's findClass executes the slave script again on every fmi2Instantiate
        # and keeps the classes it defines alive (a leaked list of their MRO): hand back the
        # class of the first import, so that each instantiation leaks no new class and code
        # (docs/fmi_hardening.md, "Leak").
        existing = getattr(sys.modules.get(cls.__module__), cls.__name__, None)
        if existing is not cls and getattr(existing, "__fmi_guarded__", False):
            return existing
        cls.__fmi_guarded__ = True
        init = cls.__init__

        @functools.wraps(init)
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            init(self, *args, **kwargs)
            _weaken(self)
            if not status_channel(self):  # pythonfmu's library: its findClass releases the dict
                _keep_module_dict(cls)

        cls.__init__ = __init__
        log = cls.log

        @functools.wraps(log)
        def log_escaped(self, msg: str, *args: Any, **kwargs: Any) -> None:
            # an FMI 2.0 logger message is a printf format (FMI 2.0.x, section 2.1.5): a "%" of
            # the text must reach the host as "%%", or "10 % on" prints as "10 1n"
            log(self, str(msg).replace("%", "%%"), *args, **kwargs)

        cls.log = log_escaped
        none = lambda *a: None  # noqa: E731
        table = {
            "setup_experiment": ("fmi2SetupExperiment", lambda s, t, *a: (_require(s, "fmi2SetupExperiment", INSTANTIATED),
                                                                      _finite("fmi2SetupExperiment", startTime=t)),
                                 none, None),
            "enter_initialization_mode": ("fmi2EnterInitializationMode",
                                          lambda s: _require(s, "fmi2EnterInitializationMode", INSTANTIATED),
                                          none, INITIALIZATION),
            "exit_initialization_mode": ("fmi2ExitInitializationMode",
                                         lambda s: _require(s, "fmi2ExitInitializationMode", INITIALIZATION),
                                         none, STEP),
            "terminate": ("fmi2Terminate", lambda s: _require(s, "fmi2Terminate", STEP),
                          none, TERMINATED),
            "_get_fmu_state": ("fmi2GetFMUstate", lambda s: _require(s, "fmi2GetFMUstate", STEP, TERMINATED),
                               none, None),
            "_set_fmu_state": ("fmi2SetFMUstate", lambda s, st: _require(s, "fmi2SetFMUstate", STEP, TERMINATED),
                               none, None),
        }
        for name, (call, check, fallback, after) in table.items():
            setattr(cls, name, _entry(getattr(cls, name), call, check, fallback, errors, after))
        setattr(cls, "do_step", _entry(cls.do_step, "fmi2DoStep", _check_step, lambda *a: False, errors, soft=True))
        for kind in _TYPES:
            get, put = getattr(cls, f"get_{kind}"), getattr(cls, f"set_{kind}")
            setattr(cls, f"get_{kind}", _entry(
                get, f"fmi2Get{kind.capitalize()}", functools.partial(_check_get, kind=kind),
                lambda vrs, d=_DEFAULTS[kind]: [d] * len(vrs), errors))
            setattr(cls, f"set_{kind}", _entry(
                put, f"fmi2Set{kind.capitalize()}", functools.partial(_check_set_entry, kind=kind), none, errors))
        return cls

    return decorate


def _check_step(slave: Any, t: float, h: float) -> None:
    _require(slave, "fmi2DoStep", STEP)
    _finite("fmi2DoStep", currentCommunicationPoint=t, communicationStepSize=h)
    h_max = getattr(slave, "HOST_MAX_STEP", math.inf)
    if not (h > 0.0 and within_limit(h, h_max)):  # a step of h_max up to rounding passes (docs/hosts.md)
        bound = "> 0" if h_max == math.inf else f"in (0, {h_max:g}]"
        raise HostError(f"fmi2DoStep: communicationStepSize = {h!r} must be {bound}")


def refuse_static(call: str, exc: BaseException, fallback: Any) -> Any:
    """Refuse in a static slave method (state (de)serialization) on behalf of :func:`last_caller`.

    With the shim the refusal is logged on the calling instance and ``fallback``
    returned (the call's status becomes ``fmi2Error``); without it ``exc`` is raised
    (``fmi2Fatal``, after pinning what pythonfmu then releases twice).
    """
    caller = last_caller()
    if caller is not None and status_channel(caller):
        caller.log(f"{call} refused: {exc}", Fmi2Status.error)
        return fallback
    if caller is not None:
        _pin(caller)
    raise exc


class VrIndex(tuple):
    """``(v, index, lo, hi)``: the value references as an int array, an index into a
    buffer ordered by value reference (a slice when they are contiguous and ascending),
    and their smallest and largest value (-1 for none)."""

    __slots__ = ()


def vr_index(slave: Any, key: str, vrs: Any) -> VrIndex:
    """The :class:`VrIndex` of the value references ``vrs`` of the call ``key``.

    The last list of each call is remembered on the slave: a master repeats its
    lists every step, and one list comparison (an identity test for the second
    look-up within a call, guard then slave) replaces tens of microseconds of
    numpy conversions and checks (``docs/speed.md``, section 4).
    """
    cache = slave.__dict__.setdefault("_fmi_vr", {})
    hit = cache.get(key)
    if hit is not None and (hit[0] is vrs or hit[0] == vrs):
        cache[key] = (vrs, hit[1])
        return hit[1]
    try:
        v = np.array(vrs, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise HostError(f"value references {vrs!r} are not integers") from None
    index: slice | np.ndarray = v.astype(np.intp)
    if v.size > 1 and (np.diff(v) == 1).all():
        index = slice(int(v[0]), int(v[-1]) + 1)
    out = VrIndex((v, index, int(v.min()) if v.size else -1, int(v.max()) if v.size else -1))
    if type(vrs) is list:
        cache[key] = (vrs, out)
    return out


def _check_get(slave: Any, vrs: Any, *, kind: str) -> None:
    ix = vr_index(slave, "get_" + kind, vrs)
    ok = slave.__dict__.setdefault("_fmi_ok", {})
    if ok.get("get_" + kind) is not ix:
        _variables(slave, kind, ix[0])
        ok["get_" + kind] = ix


def _check_set_entry(slave: Any, vrs: Any, values: Any, *, kind: str) -> None:
    ix = vr_index(slave, "set_" + kind, vrs)
    ok = slave.__dict__.setdefault("_fmi_ok", {})
    if ok.get("set_" + kind) is ix:      # inputs only (see below): always settable
        if len(values) != len(vrs):
            raise HostError(f"{len(values)} values for {len(vrs)} value references")
        return
    _check_set(slave, kind, ix[0], values)
    _, settable = _table(slave)
    if ix[0].size and (settable[ix[0]] == _INPUT).all():
        ok["set_" + kind] = ix


def serialize_state(state: Any) -> bytes:
    """``fmi2SerializeFMUstate`` of a slave: the plain-array layout of :mod:`fmu_common.state_bytes`.

    Anything but a :class:`fmu_common.state_bytes.FmuState` is refused (:func:`refuse_static`).
    """
    if not isinstance(state, state_bytes.FmuState):
        return refuse_static("fmi2SerializeFMUstate", HostError(f"{state!r} is not an FMU state"), b"")
    return state_bytes.pack(state)


def deserialize_state(data: bytes, kind: str) -> Any:
    """``fmi2DeSerializeFMUstate`` of the slave ``kind``: host bytes are parsed, never unpickled.

    A damaged blob or a state of another FMU is refused (:func:`refuse_static`, ``None``).
    """
    try:
        state = state_bytes.unpack(data)
        if state.kind != kind:
            raise state_bytes.StateBytesError(f"state of {state.kind!r} cannot be restored into {kind}")
    except state_bytes.StateBytesError as exc:
        return refuse_static("fmi2DeSerializeFMUstate", exc, None)
    return state
