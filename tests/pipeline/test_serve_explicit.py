"""``rgd serve --pipeline explicit`` end to end: real sim, real LCM (private netns), an
untrained explicit-reference artifact on the sim's gantry."""

from __future__ import annotations

import time

import pytest

from rgd.daemon.client import EVENT_NAMES
from rgd.daemon.harness import DaemonProcess, wait_prompt_end
from rgd.machine_probe import MachineWitness
from tests.witness import only_machine_stalls, reach_idle

pytestmark = [pytest.mark.lcm, pytest.mark.slow]
GANTRY = ("--gantry", "--motor-timeout", "0.5")
TICK_MS = 20.0


def test_explicit_pipeline_runs_a_prompt_with_stage_timings(lcm_netns, explicit_artifacts):
    extra = ("--pipeline", "explicit", "--retarget", "fast")
    witness = MachineWitness()
    daemon = DaemonProcess(explicit_artifacts, lcm_netns, extra=extra, sim_args=GANTRY)
    startup: list = []  # a fault on the way to IDLE, reset once (a host freeze)
    with witness, daemon as d:
        reach_idle(d, witness, startup, timeout=180)
        t0 = time.monotonic()
        pid = d.client.send_prompt("wave your right hand", 2.0)
        evs = wait_prompt_end(d.client, pid, 120)
        st, t1 = d.client.status(), time.monotonic()
        if st.state_name != "DAMP":
            d.wait_state("IDLE", timeout=10)
        assert d.stop() == 0, d.stderr[-3000:]
    assert "pipeline explicit (retarget fast)" in d.stderr
    damped = st.state_name == "DAMP"  # a host freeze aged the state meanwhile: damping is right
    only_machine_stalls(witness, startup, st if damped else None, t0, t1)
    if damped:
        return
    kinds = [EVENT_NAMES[e.kind] for e in evs]
    why = [(k, e.reason) for k, e in zip(kinds, evs, strict=True)]
    assert kinds == ["accepted", "started", "finished"], why
    started, fin = evs[1], evs[2]
    assert started.pipeline == fin.pipeline == "explicit"
    stages = [started.text_ms, started.generate_ms, started.decode_ms, started.retarget_ms]
    assert all(v > 0 for v in stages), stages
    # prompt -> first action = the stages + queueing, transfer and the next tick
    other = started.since_prompt_ms - sum(stages)
    assert 0.0 <= other <= 250.0 + 3 * TICK_MS, (started.since_prompt_ms, stages)
    assert fin.full_latent_ms >= sum(stages)
    # 10 tokens -> 40 feature frames at 20 fps -> 98 reference frames at 50 Hz
    assert fin.motion_s == pytest.approx(98 / 50.0, abs=0.02)
