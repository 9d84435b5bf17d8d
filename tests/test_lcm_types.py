"""The wire protocol: generated code matches the .lcm sources, every message round-trips."""

from __future__ import annotations

import filecmp
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import lcm_types as T
from rgd.lcm_codec import PAIRS, decode, encode, from_msg, to_msg
from rgd.robot import LowCmd, LowState, Reject, SimTruth
from sim.g1_facts import NUM_JOINTS, NUM_KEY_BODIES

PKG = Path(T.__file__).parent
SOURCES = sorted(PKG.glob("*.lcm"))


def test_generated_code_matches_sources(tmp_path):
    lcm_gen = shutil.which("lcm-gen")
    assert lcm_gen, "lcm-gen ships with the lcm wheel and must be on PATH"
    subprocess.run([lcm_gen, "-p", "--ppath", str(tmp_path), *map(str, SOURCES)], check=True)
    generated = sorted(p.name for p in (tmp_path / "lcm_types").glob("*.py"))
    committed = sorted(p.name for p in PKG.glob("*.py"))
    assert generated == committed
    for name in generated:
        assert filecmp.cmp(tmp_path / "lcm_types" / name, PKG / name, shallow=False), name


def test_all_channels_have_types():
    names = {p.stem for p in SOURCES}
    assert names == {
        "lowcmd_t",
        "lowstate_t",
        "sim_truth_t",
        "prompt_t",
        "prompt_event_t",
        "control_t",
        "status_t",
    }


def test_array_sizes_match_robot_facts():
    assert T.lowcmd_t().q.__len__() == NUM_JOINTS
    assert len(T.lowstate_t().tau_est) == NUM_JOINTS
    assert len(T.sim_truth_t().keybody_pos) == NUM_KEY_BODIES


def test_reject_codes_match_wire_constants():
    for r in Reject:
        assert getattr(T.lowstate_t, f"REJECT_{r.name}") == r.value


def _random_scalar(typ: str, rng):
    if typ == "double":
        return float(rng.normal() * 100)
    if typ == "int64_t":
        return int(rng.integers(-(2**62), 2**62))
    if typ == "int8_t":
        return int(rng.integers(-128, 128))
    if typ == "boolean":
        return bool(rng.integers(0, 2))
    if typ == "string":
        return "prompt ✓ " + str(rng.integers(0, 1000))
    raise AssertionError(f"no generator for LCM type {typ}")


def _random_fill(msg, rng):
    """Fill every field of a generated message with random values of its LCM type."""
    for name, typ, dims in zip(msg.__slots__, msg.__typenames__, msg.__dimensions__, strict=True):
        if dims is None:
            value = _random_scalar(typ, rng)
        elif len(dims) == 1:
            value = [_random_scalar(typ, rng) for _ in range(dims[0])]
        else:
            value = [[_random_scalar(typ, rng) for _ in range(dims[1])] for _ in range(dims[0])]
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize("cls", [getattr(T, p.stem) for p in SOURCES], ids=lambda c: c.__name__)
def test_message_roundtrip(cls):
    rng = np.random.default_rng(0)
    msg = _random_fill(cls(), rng)
    back = cls.decode(msg.encode())
    for name in msg.__slots__:
        a, b = getattr(back, name), getattr(msg, name)
        if isinstance(a, (list, tuple)):
            a = [list(x) if isinstance(x, (list, tuple)) else x for x in a]
            b = [list(x) if isinstance(x, (list, tuple)) else x for x in b]
        assert a == b, name


def test_wrong_fingerprint_refused():
    data = T.lowstate_t().encode()
    with pytest.raises(ValueError):
        decode(data, LowCmd)
    with pytest.raises(ValueError):
        decode(b"\x00\x01garbage", LowCmd)


@pytest.mark.parametrize("cls", list(PAIRS), ids=lambda c: c.__name__)
def test_dataclass_codec_roundtrip(cls):
    rng = np.random.default_rng(1)
    msg = _random_fill(PAIRS[cls](), rng)
    obj = from_msg(msg, cls)
    back = decode(encode(obj), cls)
    for name in msg.__slots__:
        a, b = getattr(obj, name), getattr(back, name)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    assert type(to_msg(obj)) is PAIRS[cls]


def test_codec_types():
    st = decode(encode(LowState()), LowState)
    assert st.q.dtype == np.float64 and st.q.shape == (NUM_JOINTS,)
    tr = decode(encode(SimTruth()), SimTruth)
    assert tr.keybody_pos.shape == (NUM_KEY_BODIES, 3)
    assert tr.foot_contact.dtype == bool
