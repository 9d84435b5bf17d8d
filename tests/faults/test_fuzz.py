"""Fuzzing (hypothesis, bounded): LCM channels of the sim and the daemon, and the prompt path.

Nothing may crash, every rejection has a reason, and the robot's commands stay valid."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lcm_types as T
from rgd import protocol
from rgd.daemon.client import _encode_raw_prompt
from rgd.daemon.prompts import PromptGate, PromptRejected
from rgd.lcm_codec import encode
from rgd.machine_probe import MachineWitness, cpu_times, steal_pct
from rgd.robot import CommandLimits, LowCmd, LowState, Reject, check_command
from sim.g1_facts import G1
from tests.faults.rig import Rig, only_a_machine_stall, record
from tests.witness import steal_share

# the budget: RGD_FUZZ_EXAMPLES per property (docs/reliability.md reports a longer run)
FUZZ = settings(
    max_examples=int(os.environ.get("RGD_FUZZ_EXAMPLES", "300")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)

extreme = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 1e6, -1e6]),
)
joint_arrays = st.lists(extreme, min_size=23, max_size=23).map(np.array)


def lowcmd_bytes() -> st.SearchStrategy[bytes]:
    valid = st.builds(
        lambda q, dq, kp, kd, tau, mode, seq: encode(LowCmd(
            q=q, dq=dq, kp=kp, kd=kd, tau_ff=tau, mode=mode, seq=seq, source_id=5)),
        joint_arrays, joint_arrays, joint_arrays, joint_arrays, joint_arrays,
        st.integers(-128, 127), st.integers(-(2**63), 2**63 - 1),
    )  # fmt: skip
    good = encode(LowCmd.position(G1.home_q, stand=True, seq=1))
    truncated = st.integers(0, len(good) - 1).map(lambda n: good[:n])
    wrong_fp = st.binary(min_size=8, max_size=8).map(lambda fp: fp + good[8:])
    return st.one_of(valid, st.binary(max_size=2000), truncated, wrong_fp)


@pytest.fixture(scope="module")
def bridge(lcm_netns):
    from sim.config import G1SimConfig, SimRunConfig
    from sim.lcm_bridge import SimBridge

    return SimBridge(
        SimRunConfig(
            sim=G1SimConfig(latency_ms=(0.0, 0.0), motor_timeout_s=5.0),
            paced=False,
            status_line=False,
        )
    )


@FUZZ
@given(data=lowcmd_bytes())
def test_sim_command_channel_fuzz(bridge, data):
    """Any bytes on G1_LOWCMD: the sim survives and only ever applies a valid command."""
    sim = bridge.sim
    bridge._on_cmd(protocol.LOWCMD, data)
    bridge.tick(int(time.time() * 1e6))
    assert np.isfinite(sim.data.qpos).all() and np.isfinite(sim.data.ctrl).all()
    a = sim.idx.actuator_ids
    kp = -sim.model.actuator_biasprm[a, 1] / sim.kp_scale
    kd = -sim.model.actuator_biasprm[a, 2]
    limits = CommandLimits.from_facts(G1, sim.cfg.gain_bound_scale)
    assert (kp >= 0).all() and (kp <= limits.kp_max + 1e-9).all()
    assert (kd >= 0).all() and (kd <= limits.kd_max + 1e-9).all()
    if sim.link.last_reject not in (Reject.NONE, Reject.UNDECODABLE):
        assert sim.link.last_reject.text


prompt_texts = st.one_of(
    st.text(max_size=600),
    st.text(alphabet=st.characters(codec="utf-8"), min_size=1, max_size=50),
    st.sampled_from(
        [
            "",
            " ",
            "\x00",
            "walk\x1b[2J",
            "'; DROP TABLE prompts; --",
            "$(reboot)",
            "`rm -rf /`",
            "😀" * 300,
            "a" * 10_000,
            "wave\u202e right",
            "\ud7ff hand",
            "🤖 do a backflip 🤸",
        ]
    ),
)
prompt_bytes = st.one_of(
    prompt_texts.map(lambda t: t.encode("utf-8", "surrogatepass")),
    st.binary(max_size=600),
)


@FUZZ
@given(text=prompt_bytes, duration=extreme)
def test_prompt_path_fuzz(text, duration):
    """Every prompt is accepted as clean text or rejected with a reason; nothing else."""
    gate = PromptGate(500, 1e6, 10**6, 4, 30.0)
    m = T.prompt_t()
    m.utime, m.id, m.duration_s = 1, "fuzz", duration
    try:
        p = gate.admit(_encode_raw_prompt(m, text), 0.0)
    except PromptRejected as e:
        assert e.reason and e.prompt_id in ("", "fuzz")
        return
    assert 0 < len(p.text) <= 500
    assert not any(ord(c) < 32 for c in p.text)
    assert p.duration_s is None or 0 < p.duration_s <= 30.0


@FUZZ
@given(data=st.one_of(st.binary(max_size=1000), prompt_bytes))
def test_prompt_garbage_bytes(data):
    try:
        PromptGate(500, 1e6, 10**6, 4, 30.0).admit(data, 0.0)
    except PromptRejected as e:
        assert e.reason


def _garbage(rng: np.random.Generator, template: bytes) -> bytes:
    kind = rng.integers(4)
    if kind == 0:
        return rng.bytes(int(rng.integers(0, 1500)))
    if kind == 1:
        return template[: int(rng.integers(0, len(template)))]
    if kind == 2:
        return rng.bytes(8) + template[8:]
    b = bytearray(template)
    for _ in range(5):
        b[int(rng.integers(8, len(b)))] = int(rng.integers(256))
    return bytes(b)


def test_daemon_channels_fuzz_over_lcm(lcm_netns, random_artifacts):
    """10 s of garbage on every channel the daemon listens to, against a running daemon."""
    rng = np.random.default_rng(0)
    templates = {
        protocol.LOWSTATE: encode(LowState()),
        protocol.LOWCMD: encode(LowCmd.position(G1.home_q)),
        protocol.PROMPT: _encode_raw_prompt(T.prompt_t(), b"walk"),
        protocol.CONTROL: T.control_t().encode(),
    }
    sent = 0
    # the witness lets a host freeze on the way to IDLE be reset (a clean-clone CI run: stale state
    # 61 ms at 9-36 % steal), checked against the probes below; the fuzz is what is judged
    with MachineWitness() as machine, Rig(random_artifacts, machine=machine) as rig:
        before, cpu0 = rig.status(), cpu_times()
        pub = rig.robot._pub
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end:
            ch = list(templates)[int(rng.integers(len(templates)))]
            pub.publish(ch, _garbage(rng, templates[ch]))
            sent += 1
            time.sleep(0.002)
        time.sleep(0.5)
        after, steal = rig.status(), steal_pct(cpu0, cpu_times()) or 0.0
        cmds = [c for _, c in rig.lowcmds() if c.source_id == after.source_id]
    limits = CommandLimits.from_facts(G1)
    bad = [c for c in cmds if check_command(_to_cmd(c), limits) != Reject.NONE]
    record(
        "LCM channel fuzz vs daemon (10 s)",
        f"{sent} garbage messages; daemon {after.state_name}; {len(bad)} invalid commands",
    )
    # mutated but well-formed lowstate/lowcmd messages are indistinguishable from a real robot
    # or a second controller: damping (with the reason) is then the right answer
    only_a_machine_stall(None, machine, 0.0, 0.0, rig)
    # 10.5 s at 50 Hz: 450 ticks at least, less what the hypervisor took meanwhile
    assert after.ticks > before.ticks + 450 - steal_share(steal, 525), ("the loop stopped", steal)
    assert after.state_name == "IDLE" or (after.state_name == "DAMP" and after.fault_reason)
    assert not bad


def _to_cmd(m: T.lowcmd_t) -> LowCmd:
    return LowCmd(
        q=np.array(m.q),
        dq=np.array(m.dq),
        kp=np.array(m.kp),
        kd=np.array(m.kd),
        tau_ff=np.array(m.tau_ff),
        mode=m.mode,
        seq=m.seq,
    )
