"""``rgd sim`` as a separate process over LCM (inside the session's private network namespace)."""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest

from rgd import protocol
from rgd.lcm_codec import decode, encode
from rgd.robot import LowCmd, LowState, MotorMode, Reject
from sim.g1_facts import G1
from tests.conftest import rgd_exe, wait_for
from tests.lcm_helpers import Peer

pytestmark = pytest.mark.lcm


def now_us() -> int:
    return time.time_ns() // 1000


def start_sim(spawn, url, *extra):
    proc = spawn(*rgd_exe(), "sim", "--lcm-url", url, "--quiet", "--json", *extra)
    return proc


def states(peer: Peer) -> list[LowState]:
    return [decode(b, LowState) for _, b in peer.messages(protocol.LOWSTATE)]


@pytest.mark.realtime
def test_latency_window_and_motor_timeout(lcm_netns, spawn):
    url = lcm_netns
    peer = Peer(url, (protocol.LOWSTATE,))
    sim = start_sim(spawn, url, "--latency-ms", "18:30", "--motor-timeout", "0.1")
    assert wait_for(lambda: len(peer.messages(protocol.LOWSTATE)) > 50, 20.0), "no lowstate"
    sent: dict[int, int] = {}
    period = 0.02
    t_next = time.monotonic()
    for seq in range(1, 151):  # 3 s at 50 Hz
        st = decode(peer.messages(protocol.LOWSTATE)[-1][1], LowState)
        cmd = LowCmd.position(G1.home_q, stand=True, seq=seq, state_seq=st.seq, source_id=42)
        cmd.utime = now_us()
        sent[seq] = cmd.utime
        peer.publish(protocol.LOWCMD, encode(cmd))
        t_next += period
        time.sleep(max(0.0, t_next - time.monotonic()))
    t_last_pub = time.time()
    time.sleep(0.4)
    got = states(peer)
    peer.close()
    rc, out, err = sim.stop()
    assert rc == 0, err

    applied = {}
    for s in got:
        if s.cmd_applied_seq > 0 and s.cmd_applied_seq not in applied:
            applied[s.cmd_applied_seq] = s.cmd_applied_utime
    lat_ms = np.array([(applied[k] - sent[k]) / 1e3 for k in applied])
    assert len(lat_ms) >= 140, f"only {len(lat_ms)} of 150 commands seen applied"
    summary = json.loads(out)
    # The sim's own delay: 18-30 ms from receipt, applied at the nearest 2 ms tick.
    injected = summary["injected_delay_ms"]
    assert injected["min"] >= 17.0 and injected["max"] <= 31.0, injected
    # End to end adds the wire, a receive that waits out one physics step (<= 1 ms), and
    # however late the sim's own tick woke (measured by the sim, so a host stall is seen).
    late_ms = summary["period_error_max_ms"]
    assert lat_ms.min() >= 17.0 and lat_ms.max() <= 31.0 + 1.0 + late_ms, (lat_ms, late_ms)
    assert lat_ms.max() - lat_ms.min() > 6.0, "delays should spread over the window"
    # Spread over the window, U(18, 30): p10 19.2, p90 28.8. Judged on the sim's own draws, since
    # a loaded host shifts end-to-end figures by however late either process woke.
    assert injected["p10"] < 21.0 and injected["p90"] > 27.0, injected
    assert 21.0 < injected["p50"] < 27.0, injected

    # motor timeout: damping within 0.1 s of the last command's arrival
    damp = [s for s in got if s.motor_mode == MotorMode.DAMPING]
    assert damp, "motors never fell back to damping"
    t_damp = damp[0].utime / 1e6
    assert 0.05 < t_damp - t_last_pub <= 0.1 + 0.01 + late_ms / 1e3
    following = [s for s in got if s.cmd_applied_seq > 0 and s.utime / 1e6 < t_last_pub]
    assert following and all(s.motor_mode == MotorMode.NORMAL for s in following)
    assert summary["commands"]["applied"] >= 140
    assert 16.0 <= summary["latency_ms"]["p50"] <= 32.0


def test_invalid_input_over_lcm_never_applied(lcm_netns, spawn):
    url = lcm_netns
    peer = Peer(url, (protocol.LOWSTATE,))
    sim = start_sim(spawn, url, "--latency-ms", "0", "--motor-timeout", "5")
    assert wait_for(lambda: len(peer.messages(protocol.LOWSTATE)) > 20, 20.0)
    good = LowCmd.position(G1.home_q, stand=True, seq=1, source_id=7)
    peer.publish(protocol.LOWCMD, encode(good))
    assert wait_for(lambda: states(peer)[-1].cmd_applied_seq == 1, 5.0)
    bad = LowCmd.position(G1.home_q, stand=True, seq=2, source_id=7)
    bad.q[0] = float("nan")
    peer.publish(protocol.LOWCMD, encode(bad))
    far = LowCmd.position(G1.home_q, stand=True, seq=3, source_id=7)
    far.q[3] = 3.5  # beyond the knee range
    peer.publish(protocol.LOWCMD, encode(far))
    peer.publish(protocol.LOWCMD, b"\x00garbage that is not a lowcmd")
    peer.publish(protocol.LOWCMD, encode(good)[:100])  # truncated
    peer.publish(protocol.LOWCMD, encode(LowState()))  # wrong fingerprint
    stale = LowCmd.position(G1.home_q, stand=True, seq=1, source_id=7)
    peer.publish(protocol.LOWCMD, encode(stale))
    assert wait_for(lambda: states(peer)[-1].cmd_undecodable >= 3, 5.0)
    time.sleep(0.2)
    last = states(peer)[-1]
    peer.close()
    rc, out, err = sim.stop()
    assert rc == 0, err
    assert last.cmd_applied_seq == 1
    assert last.cmd_rejected == 3
    assert last.cmd_undecodable == 3
    assert last.motor_mode == MotorMode.NORMAL
    summary = json.loads(out)
    assert summary["commands"]["rejected_by_reason"] == {
        "nonfinite": 1,
        "q_range": 1,
        "stale_seq": 1,
    }
    assert last.last_reject == Reject.STALE_SEQ
    assert not summary["fell"]


def test_cli_unpaced_json_summary(lcm_netns, spawn):
    proc = start_sim(spawn, lcm_netns, "--duration", "5", "--unpaced")
    out, err = proc.p.communicate(timeout=120)
    assert proc.p.returncode == 0, err
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1
    summary = json.loads(lines[0])
    for key in ("rtf", "state_rate_hz", "pelvis_height_min", "fell"):
        assert key in summary
    assert summary["fell"] is False
    assert summary["sim_time_s"] == pytest.approx(5.0)
    assert summary["pelvis_height_min"] > 0.7


def test_sigterm_exits_cleanly(lcm_netns, spawn):
    peer = Peer(lcm_netns, (protocol.LOWSTATE, protocol.SIM_TRUTH))
    proc = start_sim(spawn, lcm_netns)
    assert wait_for(lambda: len(peer.messages(protocol.SIM_TRUTH)) > 5, 20.0)
    rc, out, err = proc.stop(signal.SIGTERM)
    peer.close()
    assert rc == 0, err
    assert json.loads(out)["state_published"] > 0
