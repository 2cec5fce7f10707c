"""Byte layout of the serialized FMU states of both slaves (plain data, no pickle).

A serialized state is read from host data (a file a user copied, bytes a tool
stored), so it is parsed, never executed: a fixed binary header, a JSON text
header (JSON decodes to dicts, lists, strings and numbers only) and raw
little-endian arrays. Everything is checked before it is used (magic, version,
lengths, shapes, dtypes, finite values, a digest of the whole blob and the hash
of the settings the state belongs to). ``docs/fmi_hardening.md`` describes the
layout and the checks.

Layout, version 1 (all integers little-endian)::

    offset  size  content
    0       8     MAGIC  b"PLATEFMU"
    8       4     VERSION (uint32)
    12      4     H, length of the JSON header (uint32, <= MAX_HEADER)
    16      8     P, length of the array payload (uint64, <= MAX_PAYLOAD)
    24      32    SHA-256 of the canonical JSON of the settings
    56      H     JSON header: {"kind", "settings", "scalars", "arrays": [[name, dtype, shape], ...]}
    56+H    P     the arrays, in header order, C order, dtype "<f8" or "<c16"
    56+H+P  32    SHA-256 of bytes 0 .. 56+H+P

Both FMUs bundle this module (the controller as ``fmu_common.state_bytes``).
"""
from __future__ import annotations

import hashlib
import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

__all__ = ["MAGIC", "VERSION", "FmuState", "StateBytesError", "settings_hash", "pack", "unpack",
           "check_state"]

MAGIC = b"PLATEFMU"
VERSION = 1
#: Limits on the header and the payload: a hostile length field cannot make us allocate gigabytes.
MAX_HEADER = 1 << 20
MAX_PAYLOAD = 1 << 30
_FIXED = struct.Struct("<8sIIQ32s")  # magic, version, H, P, settings hash
_DIGEST = 32
_DTYPES = {"<f8": np.dtype("<f8"), "<c16": np.dtype("<c16")}


class StateBytesError(ValueError):
    """A state (bytes or object) that does not belong to this FMU instance; the message says why."""


@dataclass
class FmuState:
    """A saved FMU state: plain values only.

    Parameters
    ----------
    kind : str
        Model identifier of the FMU the state belongs to.
    settings : dict
        Everything the state's meaning depends on (parameters, grid, build sizes):
        name to int, float, bool or str. Compared with the instance's on restore.
    scalars : dict
        Scalar state values: name to int, float or bool.
    arrays : dict
        Array state values: name to real or complex ndarray.
    """

    kind: str
    settings: dict[str, Any]
    scalars: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


def _canonical(settings: Mapping[str, Any]) -> bytes:
    # repr of a float round-trips, so equal settings give equal text
    return json.dumps(dict(settings), sort_keys=True, separators=(",", ":"), allow_nan=True).encode()


def settings_hash(settings: Mapping[str, Any]) -> bytes:
    """SHA-256 of the canonical JSON of ``settings`` (32 bytes)."""
    return hashlib.sha256(_canonical(settings)).digest()


def pack(state: FmuState) -> bytes:
    """Serialize ``state`` into the version-1 layout.

    Parameters
    ----------
    state : FmuState
        Arrays must be real or complex; they are stored as ``<f8`` or ``<c16``.

    Returns
    -------
    bytes
    """
    arrays, specs = [], []
    for name, a in state.arrays.items():
        a = np.asarray(a)
        dt = "<c16" if np.iscomplexobj(a) else "<f8"
        arrays.append(np.ascontiguousarray(a, dtype=_DTYPES[dt]).tobytes())
        specs.append([name, dt, list(a.shape)])
    header = json.dumps({"kind": state.kind, "settings": state.settings, "scalars": state.scalars,
                         "arrays": specs}, sort_keys=True, allow_nan=False).encode()
    payload = b"".join(arrays)
    body = _FIXED.pack(MAGIC, VERSION, len(header), len(payload), settings_hash(state.settings)) + header + payload
    return body + hashlib.sha256(body).digest()


def _parse_header(raw: bytes) -> dict:
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateBytesError(f"state header is not valid JSON ({exc})") from None
    if not (isinstance(header, dict) and isinstance(header.get("kind"), str)
            and isinstance(header.get("settings"), dict) and isinstance(header.get("scalars"), dict)
            and isinstance(header.get("arrays"), list)):
        raise StateBytesError("state header lacks kind, settings, scalars or arrays")
    for name, value in header["scalars"].items():
        if isinstance(value, bool):
            continue
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise StateBytesError(f"state scalar {name} = {value!r} is not a finite number")
    return header


def unpack(data: bytes) -> FmuState:
    """Parse and check bytes written by :func:`pack`.

    Parameters
    ----------
    data : bytes
        Host data; anything may be in it.

    Returns
    -------
    FmuState

    Raises
    ------
    StateBytesError
        Wrong magic or version, truncated or overlong data, digest mismatch, a
        malformed header, a bad array spec or non-finite values.
    """
    data = bytes(data)
    n = len(data)
    if n < _FIXED.size + _DIGEST:
        raise StateBytesError(f"state of {n} bytes is shorter than the {_FIXED.size + _DIGEST}-byte frame")
    magic, version, h, p, shash = _FIXED.unpack_from(data)
    if magic != MAGIC:
        raise StateBytesError(f"not a state of this FMU (magic {magic!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise StateBytesError(f"state layout version {version} is not supported (this FMU reads {VERSION})")
    if h > MAX_HEADER or p > MAX_PAYLOAD or n != _FIXED.size + h + p + _DIGEST:
        raise StateBytesError(f"state of {n} bytes does not match its header (JSON {h} B, arrays {p} B): "
                              "truncated or extended")
    if hashlib.sha256(data[:-_DIGEST]).digest() != data[-_DIGEST:]:
        raise StateBytesError("state digest mismatch: the bytes were altered")
    header = _parse_header(data[_FIXED.size:_FIXED.size + h])
    if settings_hash(header["settings"]) != shash:
        raise StateBytesError("state settings do not match their hash")
    arrays, offset, payload = {}, 0, data[_FIXED.size + h:-_DIGEST]
    for spec in header["arrays"]:
        if not (isinstance(spec, list) and len(spec) == 3 and isinstance(spec[0], str) and spec[1] in _DTYPES
                and isinstance(spec[2], list) and all(isinstance(d, int) and 0 <= d <= MAX_PAYLOAD for d in spec[2])):
            raise StateBytesError(f"bad array spec {spec!r} in state header")
        name, dt, shape = spec
        size = _DTYPES[dt].itemsize * math.prod(shape)
        if offset + size > len(payload):
            raise StateBytesError(f"state array {name} of shape {tuple(shape)} overruns the payload")
        a = np.frombuffer(payload, dtype=_DTYPES[dt], count=math.prod(shape), offset=offset).reshape(shape)
        if not np.all(np.isfinite(a)):
            raise StateBytesError(f"state array {name} holds non-finite values")
        arrays[name] = a.copy()
        offset += size
    if offset != len(payload):
        raise StateBytesError(f"state payload has {len(payload) - offset} bytes beyond its arrays")
    return FmuState(header["kind"], header["settings"], header["scalars"], arrays)


def check_state(state: Any, kind: str, settings: Mapping[str, Any],
                shapes: Mapping[str, tuple[int, ...]], scalars: tuple[str, ...] = ()) -> FmuState:
    """Check that ``state`` belongs to an instance of ``kind`` with ``settings``.

    Parameters
    ----------
    state : object
        What the host passed as an FMU state (may be anything).
    kind : str
        Model identifier of the instance.
    settings : mapping
        The instance's settings (compared key by key; differences are named).
    shapes : mapping
        Required arrays: name to shape.
    scalars : tuple of str
        Required scalar names.

    Returns
    -------
    FmuState
        ``state`` itself.

    Raises
    ------
    StateBytesError
        The state is of another kind, parameter set, grid or shape.
    """
    if not isinstance(state, FmuState):
        raise StateBytesError(f"not an FMU state of {kind} (got {type(state).__name__})")
    if state.kind != kind:
        raise StateBytesError(f"state of {state.kind!r} cannot be restored into {kind}")
    if settings_hash(state.settings) != settings_hash(settings):
        keys = sorted(set(state.settings) | set(settings))
        diff = [f"{k}: state {state.settings.get(k, '(missing)')!r}, instance {settings.get(k, '(missing)')!r}"
                for k in keys if state.settings.get(k) != settings.get(k)]
        raise StateBytesError("state belongs to other settings: " + "; ".join(diff or ["(hash differs)"]))
    for name, shape in shapes.items():
        a = state.arrays.get(name)
        if a is None or tuple(a.shape) != tuple(shape):
            got = None if a is None else tuple(a.shape)
            raise StateBytesError(f"state array {name} has shape {got}, this instance needs {tuple(shape)}")
    missing = [s for s in scalars if s not in state.scalars]
    if missing:
        raise StateBytesError(f"state lacks the scalars {missing}")
    return state
