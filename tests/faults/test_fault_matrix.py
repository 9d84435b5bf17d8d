"""The fault-injection matrix (issue 9): each case asserts the observed outcome and the time to
it, on real processes over LCM in the private network namespace."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time

import pytest

import lcm_types as T
from rgd.daemon.harness import wait_prompt_end
from rgd.machine_probe import MachineWitness
from tests.faults.rig import CTRL_URL, ROBOT_URL, TICK, Rig, only_a_machine_stall, record, rgd
from tests.witness import STALL_FAULTS, lateness, misses_explained

pytestmark = [pytest.mark.lcm, pytest.mark.faults, pytest.mark.realtime]
DAMP = T.status_t.DAMP
SIM_TICK = 0.002  # rgd sim publishes lowstate at 500 Hz


def is_damp(s) -> bool:
    return s.state == DAMP


def test_sim_killed_mid_motion(lcm_netns, random_artifacts):
    with Rig(random_artifacts) as rig:
        pid = rig.client.send_prompt("walk forward", 5.0)
        assert rig.wait_status(lambda s: s.state == T.status_t.EXECUTE, 20), "never started"
        time.sleep(0.5)
        rig.sim.send_signal(signal.SIGKILL)
        rig.sim.wait()
        s = rig.wait_status(is_damp, 5)
        time.sleep(0.2)
        last_state = max(m.utime for _, m in rig.lowstates()) / 1e6
        t_damp = rig.first_damping_after(last_state)
        cmd_stamps = [c.utime / 1e6 for _, c in rig.lowcmds()]
        evs = wait_prompt_end(rig.client, pid, 2)
    assert s is not None and s.fault_reason.startswith("stale state")
    dt = t_damp - last_state
    record("sim killed mid-motion", f"DAMP ({s.fault_reason})", dt)
    # stale after 3 ticks, detected at the next tick (plus however late the daemon's ticks were)
    late = lateness(cmd_stamps, TICK, last_state, t_damp)
    assert dt <= 3 * TICK + TICK + 0.005 + late, (dt, late)
    assert [e.kind for e in evs][-1] == T.prompt_event_t.PREEMPTED


def test_daemon_killed_sim_motor_timeout(lcm_netns, random_artifacts):
    with Rig(random_artifacts, sim_args=("--motor-timeout", "0.2")) as rig:
        time.sleep(0.5)
        rig.daemon.proc.send_signal(signal.SIGKILL)
        rig.daemon.proc.wait()
        time.sleep(0.6)
        cmds = [c for _, c in rig.lowcmds()]
        states = [s for _, s in rig.lowstates()]
    t_last_cmd = max(c.utime for c in cmds) / 1e6
    damp = [
        s
        for s in states
        if s.motor_mode == T.lowstate_t.MOTOR_DAMPING and s.utime / 1e6 > t_last_cmd
    ]
    assert damp, "the robot never fell back to damping"
    dt = damp[0].utime / 1e6 - t_last_cmd
    record("daemon killed", "robot motors DAMPING (motor timeout 0.2 s)", dt)
    # timeout counted from the last command's arrival (plus however late the sim's ticks were)
    late = lateness([s.utime / 1e6 for s in states], SIM_TICK, t_last_cmd, t_last_cmd + dt)
    assert 0.15 <= dt <= 0.2 + 0.03 + late, (dt, late)


def test_sim_restarted_needs_reset(lcm_netns, random_artifacts):
    with Rig(random_artifacts) as rig:
        rig.sim.send_signal(signal.SIGKILL)
        rig.sim.wait()
        assert rig.wait_status(is_damp, 5)
        rig.start_sim()
        time.sleep(2.0)
        s = rig.status()
        t_restart = time.time() - 2.0
        normal_after = [
            c
            for _, c in rig.lowcmds()
            if c.utime / 1e6 > t_restart + 0.5 and c.mode == T.lowcmd_t.MODE_NORMAL
        ]
        pid = rig.client.send_prompt("wave your right hand", 2.0)
        evs = wait_prompt_end(rig.client, pid, 5)
        t0 = time.monotonic()
        rig.client.control(T.control_t.RESET, lambda s: s.state != DAMP)
        rig.daemon.wait_state("IDLE", timeout=30)
        t_idle = time.monotonic() - t0
    assert s.state == DAMP and s.fault_reason.startswith("stale state")
    assert not normal_after, "motion resumed without a reset"
    assert [e.kind for e in evs] == [T.prompt_event_t.REJECTED]
    record("sim restarted", "stays DAMP until rgd reset; reset -> STAND -> IDLE", t_idle)


LOSS = [("cmd", 0.05), ("cmd", 0.2), ("cmd", 0.5), ("state", 0.05), ("state", 0.2), ("state", 0.5)]


@pytest.mark.parametrize("where,p", LOSS, ids=[f"{w}-{int(p * 100)}pct" for w, p in LOSS])
def test_packet_loss(lcm_netns, random_artifacts, where, p):
    arg = "--drop-cmd" if where == "cmd" else "--drop-state"
    hold_s = 8.0
    machine = MachineWitness()
    with machine, Rig(random_artifacts, netem=(arg, str(p), "--seed", "1"), machine=machine) as rig:
        t0 = time.monotonic()
        s = rig.wait_status(is_damp, hold_s)
        dt = time.monotonic() - t0
        final = s or rig.status()
    if s is None:
        record(f"{int(p * 100)}% loss on {where}", f"keeps running ({final.state_name})", hold_s)
    else:
        record(f"{int(p * 100)}% loss on {where}", f"DAMP ({s.fault_reason})", dt)
        assert s.fault_reason, "damping without a reason"
    tolerated = p <= 0.05 or where == "state"  # a fault here is not ours
    only_a_machine_stall(s if tolerated else None, machine, t0, t0 + dt, rig)
    if where == "cmd" and p >= 0.5:
        assert s is not None and "motors in damping" in s.fault_reason


def test_traffic_stall_200ms(lcm_netns, random_artifacts):
    with Rig(random_artifacts, netem=("--stall-at", "3.0", "--stall", "0.2")) as rig:
        s = rig.wait_status(is_damp, 12)
    assert s is not None
    record("200 ms network stall", f"DAMP ({s.fault_reason})")
    assert s.fault_reason.startswith("stale state")


def test_daemon_stall_200ms_watchdog(lcm_netns, random_artifacts):
    with Rig(random_artifacts) as rig:
        time.sleep(0.5)
        rig.daemon.proc.send_signal(signal.SIGSTOP)
        time.sleep(0.2)
        rig.daemon.proc.send_signal(signal.SIGCONT)
        t0 = time.monotonic()
        s = rig.wait_status(is_damp, 3)
        dt = time.monotonic() - t0
    assert s is not None
    record("200 ms daemon stall (SIGSTOP)", f"DAMP ({s.fault_reason})", dt)
    assert s.fault_reason.startswith("watchdog")  # our own stall, named as such


@pytest.mark.parametrize("jump_s", [3600.0, -3600.0], ids=["forward_1h", "back_1h"])
def test_sender_clock_jump(lcm_netns, random_artifacts, jump_s):
    machine = MachineWitness()
    netem = ("--clock-jump-at", "0", "--clock-jump", str(jump_s))
    with machine, Rig(random_artifacts, netem=netem, machine=machine) as rig:
        t0 = time.monotonic()
        s = rig.wait_status(is_damp, 5)
        final = rig.status()
        t1 = time.monotonic()
    record(
        f"robot clock jump {jump_s:+.0f} s",
        f"no effect ({final.state_name})" if s is None else f"DAMP ({s.fault_reason})",
    )
    only_a_machine_stall(s, machine, t0, t1, rig)
    assert s is not None or final.state_name == "IDLE"
    assert final.state_age_ms < 3 * TICK * 1e3  # ages come from arrival time, not sender clock


def test_second_daemon_refused(lcm_netns, random_artifacts):
    with MachineWitness() as machine, Rig(random_artifacts, machine=machine) as rig:
        ours = {c.source_id for _, c in rig.lowcmds()}
        t0 = time.monotonic()
        # it refuses before importing torch or starting threads; niced: on 2 cores its Python
        # start and artifact hashing could still starve the running sim past the 60 ms stale
        # limit, which is CPU contention (test_cpu_contention), not what this case is about
        r = subprocess.run(
            [
                "nice",
                "-n",
                "19",
                *rgd("serve", "--artifacts", random_artifacts, "--lcm-url", ROBOT_URL),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        dt = time.monotonic() - t0
        s = rig.status()
        t1 = time.monotonic()
        sources = {c.source_id for _, c in rig.lowcmds()}
    record("second daemon on the same URL", "refused at start (exit 1)", dt)
    assert r.returncode == 1 and "another controller" in r.stderr
    assert len(ours) == 1 and sources == ours, "the refused daemon put commands on the wire"
    # only a host freeze may take the first one down meanwhile
    only_a_machine_stall(None if s.state_name == "IDLE" else s, machine, t0, t1, rig)


def test_artifact_swapped_on_disk(lcm_netns, random_artifacts, tmp_path):
    art = tmp_path / "art"
    shutil.copytree(random_artifacts, art)
    with Rig(str(art)) as rig:
        before = rig.status()
        (art / "student.ts").write_bytes(b"not a model")
        m = json.loads((art / "manifest.json").read_text())
        m["name"] = "swapped"
        (art / "manifest.json").write_text(json.dumps(m))
        time.sleep(2.0)
        after = rig.status()
    assert after.state_name == "IDLE" and after.artifact == before.artifact == "random"
    assert after.ticks > before.ticks + 80
    r = subprocess.run(
        rgd("serve", "--artifacts", str(art), "--lcm-url", CTRL_URL),
        capture_output=True,
        text=True,
        timeout=60,
    )
    record("artifact swapped on disk", "no effect while running; restart refuses (sha256)")
    assert r.returncode == 2 and "student.ts" in r.stderr


def test_disk_full_for_log(lcm_netns, random_artifacts, tmp_path):
    if os.geteuid() != 0 or not shutil.which("unshare"):
        pytest.skip("needs root to mount a small tmpfs in a private mount namespace")
    log_dir = tmp_path / "tiny"
    log_dir.mkdir()
    prefix = (
        "unshare",
        "-m",
        "sh",
        "-c",
        f'mount -t tmpfs -o size=256k tmpfs "{log_dir}" && exec "$@"',
        "sh",
    )
    machine = MachineWitness()
    with machine, Rig(random_artifacts, log_dir=log_dir, serve_prefix=prefix) as rig:
        before = rig.status()
        t0 = time.monotonic()
        s = rig.wait_status(lambda s: s.logging.startswith("stopped"), 10)
        time.sleep(1.0)
        after = rig.status()
        t1 = time.monotonic()
    assert s is not None, "log never reported stopping"
    record("disk full for the log", f"loop unaffected; status logging: {s.logging!r}")
    assert "space" in s.logging
    assert after.state_name == "IDLE"
    # a busy machine may miss one or two; more only where the probes saw the host stall
    missed = after.deadline_misses - before.deadline_misses
    assert missed <= 2 + misses_explained(machine, t0, t1, TICK), (missed, machine.result)
    assert after.loop_rate_hz == pytest.approx(50.0, abs=1.5)


def _contended(rig: Rig) -> tuple[T.status_t | None, T.status_t, T.status_t]:
    """8 s with a busy process per core: (the DAMP status or None, before, after)."""
    before = rig.status()
    hogs = [subprocess.Popen(["python3", "-c", "while True: pass"]) for _ in range(2)]
    try:
        s = rig.wait_status(is_damp, 8)
    finally:
        for h in hogs:
            h.kill()
    # read after the hogs are gone: this observer runs at normal priority and can be starved
    # beside real-time daemon and sim; a fault is latched, so it is still there to see
    after = rig.status()
    if s is None and is_damp(after):
        s = after
    return s, before, after


def _contention_outcome(s, before, after) -> str:
    misses = after.deadline_misses - before.deadline_misses
    if s is None:
        return f"no fault; jitter p99 {after.jitter_p99_ms:.2f} ms, {misses} missed deadlines"
    return f"DAMP ({s.fault_reason})"


def test_cpu_contention(lcm_netns, random_artifacts):
    with Rig(random_artifacts) as rig:
        s, before, after = _contended(rig)
    record("CPU contention (2 busy processes)", _contention_outcome(s, before, after))
    if s is not None:  # at normal priority the hogs can keep the loop waiting for a core
        assert s.fault_reason.startswith(STALL_FAULTS)
    assert after.jitter_p99_ms >= 0 and after.loop_rate_hz > 0


# slow (out of the default run, in bench/reliability_report.py): in one clean-clone CI run the
# FIFO loop stalled 120 ms with no host stall seen, likely a GIL priority inversion (a
# SCHED_OTHER thread of the daemon holding the GIL while the hogs run); open, see
# docs/reliability.md ("Status").
@pytest.mark.slow
def test_cpu_contention_realtime(lcm_netns, random_artifacts):
    """As a robot runs it: daemon and sim at SCHED_FIFO keep their rate beside the hogs."""
    rt = ("--rt-priority", "50")
    with (
        MachineWitness() as machine,
        Rig(random_artifacts, sim_args=rt, serve_args=rt, machine=machine) as rig,
    ):
        t0 = time.monotonic()
        s, before, after = _contended(rig)
        t1 = time.monotonic()
    record("CPU contention, --rt-priority 50", _contention_outcome(s, before, after))
    only_a_machine_stall(s, machine, t0, t1, rig)
    if s is None:
        assert after.loop_rate_hz == pytest.approx(50.0, abs=1.5)


def _stale(ms: int) -> T.status_t:
    s = T.status_t()
    s.state, s.state_name, s.fault_reason = DAMP, "DAMP", f"stale state ({ms} ms old)"
    return s


@pytest.mark.parametrize("gaps,explained", [([], False), ([[10.4, 0.08]], True)])
def test_a_start_up_fault_passes_only_with_a_witnessed_stall(gaps, explained):
    """The rig's reset-once on the way to IDLE hides nothing: the test still has to explain it."""
    machine = MachineWitness()
    machine.result = {"gaps": gaps}
    rig = Rig("unused", machine=machine)
    rig.startup_faults.append((10.0, 11.0, _stale(63)))
    if explained:
        only_a_machine_stall(None, machine, 20.0, 21.0, rig)
    else:
        with pytest.raises(AssertionError, match="no machine stall"):
            only_a_machine_stall(None, machine, 20.0, 21.0, rig)
