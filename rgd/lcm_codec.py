"""Conversion between rgd's numpy dataclasses and the generated LCM messages.

Field names are identical on both sides by construction, so one generic mapping serves every
message; a test round-trips each pair.
"""

from __future__ import annotations

import struct
from functools import cache
from typing import TypeVar

import numpy as np

import lcm_types as T
from rgd.robot import LowCmd, LowState, SimTruth

D = TypeVar("D")

PAIRS: dict[type, type] = {
    LowCmd: T.lowcmd_t,
    LowState: T.lowstate_t,
    SimTruth: T.sim_truth_t,
}


@cache
def _plan(cls: type) -> tuple[tuple[str, str], ...]:
    """How to convert each field of ``cls`` for its message: 'array', 'int', 'float', 'bool'."""
    sample = cls()
    plan = []
    for name in PAIRS[cls].__slots__:
        v = getattr(sample, name)
        if isinstance(v, np.ndarray):
            kind = "array"
        elif isinstance(v, (bool, np.bool_)):
            kind = "bool"
        elif isinstance(v, (int, np.integer)):
            kind = "int"
        else:
            kind = "float"
        plan.append((name, kind))
    return tuple(plan)


_CONVERT = {"array": lambda v: np.asarray(v).tolist(), "int": int, "float": float, "bool": bool}


def to_msg(obj) -> object:
    """Dataclass -> LCM message of the paired type."""
    msg = PAIRS[type(obj)]()
    for name, kind in _plan(type(obj)):
        setattr(msg, name, _CONVERT[kind](getattr(obj, name)))
    return msg


def from_msg(msg, cls: type[D]) -> D:
    """LCM message -> dataclass ``cls``; list fields become float64 (or bool) arrays."""
    kw = {}
    for name in type(msg).__slots__:
        value = getattr(msg, name)
        if isinstance(value, (list, tuple)):
            arr = np.asarray(value)
            value = arr.astype(bool) if arr.dtype == bool else arr.astype(np.float64)
        kw[name] = value
    return cls(**kw)


# what lcm's generated decoders raise on bytes that are not the message
DECODE_ERRORS = (ValueError, struct.error)


def try_decode(msg_cls, data: bytes):
    """``msg_cls.decode(data)``, or None when the bytes are not such a message."""
    try:
        return msg_cls.decode(data)
    except DECODE_ERRORS:
        return None


def encode(obj) -> bytes:
    return to_msg(obj).encode()


def decode(data: bytes, cls: type[D]) -> D:
    """Decode ``data`` as the message paired with ``cls``; raises ValueError on bad bytes."""
    try:
        msg = PAIRS[cls].decode(data)
    except DECODE_ERRORS as e:
        raise ValueError(f"undecodable {PAIRS[cls].__name__}: {e}") from None
    return from_msg(msg, cls)
