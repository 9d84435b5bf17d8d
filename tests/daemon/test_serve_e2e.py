"""``rgd serve`` end to end: real sim, real LCM (private netns), untrained real artifacts."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import lcm_types as T
from rgd import protocol
from rgd.cli import app, load_commands
from rgd.daemon.client import EVENT_NAMES, Client
from rgd.daemon.harness import DaemonProcess, wait_prompt_end
from rgd.daemon.replay import read_log
from rgd.daemon.soak import descendants
from rgd.machine_probe import MachineWitness, cpu_times, steal_pct
from tests.conftest import rgd_exe, wait_for
from tests.lcm_helpers import Peer
from tests.witness import (
    assert_machine_stall_explains,
    lateness,
    misses_explained,
    only_machine_stalls,
    reach_idle,
    steal_share,
)

pytestmark = [pytest.mark.lcm, pytest.mark.realtime]
TICK = 0.02
# untrained artifacts make the robot flail: keep it on the sim's gantry, as one would a real one;
# a longer motor timeout keeps a CPU-starved test machine from tripping it
GANTRY = ("--gantry", "--motor-timeout", "0.5")


def kinds(events) -> list[str]:
    return [EVENT_NAMES[e.kind] for e in events]


def test_serve_reaches_idle_prompt_runs_and_sigterm_damps(lcm_netns, random_artifacts):
    with DaemonProcess(random_artifacts, lcm_netns, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        pid = d.client.send_prompt("wave your right hand", 2.0, seed=7)
        evs = wait_prompt_end(d.client, pid, 30)
        assert {e.seed for e in evs} == {7}  # the prompt's own seed, echoed in every event
        assert kinds(evs)[:2] == ["accepted", "started"], [
            (k, e.reason) for k, e in zip(kinds(evs), evs, strict=True)
        ]
        assert kinds(evs)[-1] == "finished"
        started = evs[1]
        assert 0 < started.since_prompt_ms < 5000
        fin = evs[-1]
        assert fin.motion_s == pytest.approx(2.0, abs=0.21)
        assert fin.first_token_ms > 0 and fin.full_latent_ms >= fin.first_token_ms
        d.wait_state("IDLE", timeout=5)
        rc = d.stop(signal.SIGTERM)
        assert rc == 0, d.stderr[-3000:]
        assert "untrained student, generator, autoencoder" in d.stderr  # said, never silent
        s = read_log(d.log_file())
    cmds = s.of(protocol.LOWCMD)
    assert len(cmds) > 100
    assert all(c.mode == T.lowcmd_t.MODE_DAMPING for c in cmds[-10:])
    assert cmds[-11].mode == T.lowcmd_t.MODE_NORMAL
    summary = d.summary()
    assert summary["exit_reason"] == "SIGTERM"


def test_estop_within_two_ticks_and_reset_recovers(lcm_netns, random_artifacts):
    with DaemonProcess(random_artifacts, lcm_netns, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        peer = Peer(lcm_netns, (protocol.LOWCMD,))
        time.sleep(0.3)
        t_estop = time.time()
        s = d.client.control(T.control_t.ESTOP, lambda s: s.state == T.status_t.DAMP)
        assert s.fault_reason.startswith("e-stop")
        time.sleep(0.1)
        cmds = [T.lowcmd_t.decode(b) for _, b in peer.messages(protocol.LOWCMD)]
        peer.close()
        first_damp = next(c for c in cmds if c.mode == T.lowcmd_t.MODE_DAMPING)
        # two ticks, plus however late the daemon's own ticks ran meanwhile (a loaded host)
        late = lateness([c.utime / 1e6 for c in cmds], TICK, t_estop, first_damp.utime / 1e6)
        assert (first_damp.utime / 1e6 - t_estop) <= 2 * TICK + 0.005 + late, late
        # prompts are refused while damped, with the reason
        pid = d.client.send_prompt("walk forward")
        evs = wait_prompt_end(d.client, pid, 5)
        assert kinds(evs) == ["rejected"] and "damping" in evs[0].reason
        d.client.control(T.control_t.RESET, lambda s: s.state != T.status_t.DAMP)
        d.wait_state("IDLE", timeout=30)
        assert d.stop() == 0


def test_sim_killed_damp_within_three_ticks(lcm_netns, random_artifacts, spawn):
    sim = spawn(*rgd_exe(), "sim", "--lcm-url", lcm_netns, "--quiet", *GANTRY)
    with DaemonProcess(random_artifacts, lcm_netns, sim=False) as d:
        d.wait_state("IDLE", timeout=90)
        peer = Peer(lcm_netns, (protocol.LOWSTATE, protocol.LOWCMD))
        time.sleep(0.5)
        sim.p.send_signal(signal.SIGKILL)
        sim.p.wait()
        time.sleep(0.5)
        states = [T.lowstate_t.decode(b) for _, b in peer.messages(protocol.LOWSTATE)]
        cmds = [T.lowcmd_t.decode(b) for _, b in peer.messages(protocol.LOWCMD)]
        peer.close()
        last_state = max(s.utime for s in states) / 1e6
        first_damp = next(c for c in cmds if c.mode == T.lowcmd_t.MODE_DAMPING)
        # stale after 3 ticks, seen at the next one (plus however late the daemon's ticks ran)
        t_damp = first_damp.utime / 1e6
        late = lateness([c.utime / 1e6 for c in cmds], TICK, last_state, t_damp)
        assert t_damp - last_state <= 3 * TICK + TICK + 0.005 + late, (t_damp - last_state, late)
        st = d.client.status()
        assert st.state_name == "DAMP" and st.fault_reason.startswith("stale state")
        assert d.stop() == 0


def test_bad_prompts_rejected_over_lcm_loop_keeps_rate(lcm_netns, random_artifacts):
    machine = MachineWitness()
    with machine, DaemonProcess(random_artifacts, lcm_netns, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        c = d.client
        cases = {
            "empty": c.send_prompt(""),
            "long": c.send_prompt("w" * 501),
            "control": c.send_prompt("wave\x07 hand"),
            "utf8": c.send_prompt("", raw_text=b"wave \xff hand"),
        }
        for name, pid in cases.items():
            evs = wait_prompt_end(c, pid, 5)
            assert kinds(evs) == ["rejected"], name
            assert evs[0].reason, name
            assert evs[0].seed == -1, name
        before, cpu0, t0 = c.status(), cpu_times(), time.monotonic()
        flood = []
        for _ in range(100):  # a flood: 100 prompts per second
            flood.append(c.send_prompt("walk forward", 1.0))
            c.spin(0.01)
        c.spin(1.0)
        after, t1 = c.status(), time.monotonic()
        assert (
            after.prompts_accepted
            + after.prompts_rejected
            - (before.prompts_accepted + before.prompts_rejected)
            == 100
        )
        assert after.prompts_rejected - before.prompts_rejected >= 85
        accepted = [e for pid in flood for e in c.prompt_events(pid) if e.kind == 0]
        assert accepted and {e.seed for e in accepted} == {0}  # no seed given: rgd serve's
        rejected = [e for pid in flood for e in c.prompt_events(pid) if e.kind == 1]
        assert len(rejected) >= 80 and all(e.reason for e in rejected)
        assert {e.reason for e in rejected} <= {
            "too many prompts (flood control)",
            "queue full (4 prompts waiting)",
        }
        steal = steal_pct(cpu0, cpu_times()) or 0.0
        assert d.stop() == 0
    # the flood costs the loop nothing; where the hypervisor takes CPU time from this machine
    # meanwhile (steal), the loop loses what it takes, and only that: steal's share of the
    # ticks, and beyond that the deadlines the probes saw the host take (CI failed one miss
    # at 4 % steal, probe gaps of 5-8 ms, when below 5 % no miss was allowed)
    slowest = min(48.5, 50.0 * (1.0 - steal / 100.0) - 1.5)
    assert slowest <= after.loop_rate_hz <= 51.5, (after.loop_rate_hz, steal)
    missed = after.deadline_misses - before.deadline_misses
    allowed = steal_share(steal, after.ticks - before.ticks) + misses_explained(
        machine, t0, t1, TICK
    )
    assert missed <= allowed, (steal, missed, machine.result)


def test_second_daemon_refused(lcm_netns, random_artifacts):
    witness = MachineWitness()
    with witness, DaemonProcess(random_artifacts, lcm_netns, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        t0 = time.monotonic()
        # it refuses before importing torch (test_refuse_second_controller.py); niced so its
        # Python start and artifact hashing cannot starve the running sim on 2 loaded cores
        second = [*rgd_exe(), "serve", "--artifacts", random_artifacts, "--lcm-url", lcm_netns]
        r = subprocess.run(
            ["nice", "-n", "19", *second],
            capture_output=True,
            text=True,
            timeout=60,
        )
        st = d.client.status()
        t1 = time.monotonic()
        assert d.stop() == 0
    assert r.returncode == 1
    assert "another controller" in r.stderr
    if st.state_name != "IDLE":  # a host freeze meanwhile ages the state: damping is right
        assert_machine_stall_explains(st, witness, t0, t1)


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_a_killed_owner_takes_its_daemon_and_sim_along(lcm_netns, random_artifacts):
    """`rgd demo`, `rgd latency` or a test SIGKILLed mid-run leave no daemon or sim behind."""
    owner = (
        "import sys, time\n"
        "from rgd.daemon.harness import DaemonProcess\n"
        f"d = DaemonProcess({random_artifacts!r}, {lcm_netns!r}, sim_args=('--gantry',))\n"
        "d.__enter__()\n"
        "try:\n"
        "    d.wait_state('IDLE', timeout=90)\n"
        "except TimeoutError:\n"  # damping after a host freeze: its children run all the same
        "    pass\n"
        "print(d.proc.pid, flush=True); time.sleep(600)\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", owner], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        line = p.stdout.readline()
        assert line.strip(), f"the owner never started its daemon: {p.communicate()[1][-2000:]}"
        daemon = int(line)
        kids = descendants(daemon)  # its sim and generator worker
        assert _running(daemon) and kids
    finally:
        p.kill()
        p.wait()
    assert wait_for(lambda: not any(map(_running, [daemon, *kids])), 20.0), "left running"


def test_corrupt_manifest_refused_naming_field(tmp_path, random_artifacts):
    bad = tmp_path / "bad"
    shutil.copytree(random_artifacts, bad)
    m = json.loads((bad / "manifest.json").read_text())
    m["joint_order"] = list(reversed(m["joint_order"]))
    (bad / "manifest.json").write_text(json.dumps(m))
    r = subprocess.run(
        [*rgd_exe(), "serve", "--artifacts", str(bad)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert "joint_order" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(
        [*rgd_exe(), "serve", "--artifacts", str(tmp_path / "none")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "cannot load artifact" in r.stderr


def test_client_without_daemon_says_so(lcm_netns):
    r = subprocess.run(
        [*rgd_exe(), "prompt", "walk", "--lcm-url", lcm_netns],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 3 and "no rgd daemon answering" in r.stderr
    r = subprocess.run(
        [*rgd_exe(), "status", "--lcm-url", lcm_netns], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 3 and "no rgd daemon answering" in r.stderr


BLOCK_TRAIN = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "train" or name.startswith("train."):
            raise ImportError("train is not importable in this test")
sys.meta_path.insert(0, Block())
"""


def test_serve_path_does_not_import_train(lcm_netns, random_artifacts):
    """`rgd serve --sim` runs (and damps on exit) with `train` unimportable."""
    code = (
        BLOCK_TRAIN
        + f"""
sys.argv = ["rgd", "serve", "--sim", "--artifacts", {random_artifacts!r}, "--duration", "3",
            "--lcm-url", {lcm_netns!r}, "--sim-arg=--gantry"]
from rgd.cli import main
try:
    main()
finally:
    assert not any(m == "train" or m.startswith("train.") for m in sys.modules)
"""
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "exit: duration reached" in r.stderr
    for cmd in ("sim", "prompt", "status", "estop"):
        code = (
            BLOCK_TRAIN
            + f"""
from rgd.cli import load_commands
load_commands([{cmd!r}, "--help"])
import rgd.daemon.server, rgd.daemon.client
assert not any(m == "train" or m.startswith("train.") for m in sys.modules)
"""
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert r.returncode == 0, (cmd, r.stderr[-2000:])


def test_status_fields(lcm_netns, random_artifacts):
    # the student in the loop while idle, so that its inference time is reported
    policy_idle = ("--idle-control", "policy")
    witness = MachineWitness()
    daemon = DaemonProcess(random_artifacts, lcm_netns, extra=policy_idle, sim_args=GANTRY)
    startup: list = []  # a fault on the way to IDLE, reset once (a host freeze)
    with witness, daemon as d:
        reach_idle(d, witness, startup, timeout=90)
        s = Client(lcm_netns).status()
        assert s.artifact == "random" and s.generator in ("ready", "generating")
        assert s.state_age_ms < 3 * TICK * 1e3
        assert 45 < s.loop_rate_hz < 55
        assert "STAND->IDLE" in s.last_transition
        assert s.inference_ms > 0
        # rgd prompt, the command a user types, run in this (warm) process: a new Python
        # process starting beside sim and daemon on a 2-core host can starve the sim
        load_commands(["prompt"])
        runner, cli = CliRunner(), ["prompt", "--lcm-url", lcm_netns, "--json"]
        t0 = time.monotonic()
        wave = runner.invoke(app, [*cli, "wave", "--duration", "1", "--seed", "5", "--wait"])
        empty = runner.invoke(app, [*cli, "1234 !!!"])
        st, t1 = d.client.status(), time.monotonic()
        assert d.stop() == 0
    ticks = np.load(d.log_dir / "ticks.npz")
    assert ticks["ticks"].shape[1] == len(ticks["fields"])
    assert empty.exit_code == 1, empty.output  # refused either way
    damped = st.state_name == "DAMP"  # a host freeze aged the state meanwhile: damping is right
    only_machine_stalls(witness, startup, st if damped else None, t0, t1)
    if damped:
        return
    assert wave.exit_code == 0, wave.output
    evs = [json.loads(line) for line in wave.stdout.splitlines()]
    assert [e["kind"] for e in evs] == ["accepted", "started", "finished"]
    assert {e["seed"] for e in evs} == {5} and len({e["id"] for e in evs}) == 1
    assert evs[-1]["motion_s"] == pytest.approx(1.0, abs=0.21)
    (ev,) = map(json.loads, empty.stdout.splitlines())
    assert ev["kind"] == "rejected" and ev["reason"] == "prompt has no words"


def _threads(pid: int) -> dict[int, tuple[str, int]]:
    """tid -> (comm, scheduling policy) from /proc (0 SCHED_OTHER, 1 SCHED_FIFO, 5 SCHED_IDLE)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            stat = (task / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            out[int(task.name)] = (stat[stat.index("(") + 1 : stat.rindex(")")], int(fields[38]))
    return out


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_realtime_daemon_has_no_normal_priority_thread(lcm_netns, random_artifacts):
    """With --rt-priority every thread of the daemon is SCHED_FIFO (log writer, console,
    LCM receive, queue feeders): a SCHED_OTHER thread holding the GIL would stall the loop
    whenever other processes took its core. The generator worker is SCHED_IDLE: it must not
    inherit the loop's priority, and no waking task waits for it."""
    if os.geteuid() != 0:
        pytest.skip("SCHED_FIFO needs root or CAP_SYS_NICE")
    rt = ("--rt-priority", "50")
    with DaemonProcess(random_artifacts, lcm_netns, extra=rt, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        evs = wait_prompt_end(d.client, d.client.send_prompt("walk forward", 1.0), 30)
        assert kinds(evs)[-1] == "finished"
        threads = _threads(d.proc.pid)
        kids = {k: _threads(k) for k in _children(d.proc.pid)}
        assert d.stop() == 0
    assert len(threads) >= 4, threads  # main, LCM receive, log writer, console at least
    normal = {t: c for t, (c, pol) in threads.items() if pol != 1}
    assert not normal, f"SCHED_OTHER threads in a real-time daemon: {normal}"
    policies = {k: {pol for _, pol in ts.values()} for k, ts in kids.items()}
    assert {5} in policies.values(), f"no SCHED_IDLE child (generator worker): {policies}"
    assert {1} in policies.values(), f"sim child not real-time: {policies}"


def test_prompt_without_first_token_in_time_ends_with_reason(lcm_netns, random_artifacts):
    """A generator that gives no token in time (here: a 1 ms limit) ends the prompt with the
    reason; the late tokens are ignored and the robot stays idle."""
    extra = ("--first-token-timeout", "0.001")
    with DaemonProcess(random_artifacts, lcm_netns, extra=extra, sim_args=GANTRY) as d:
        d.wait_state("IDLE", timeout=90)
        evs = wait_prompt_end(d.client, d.client.send_prompt("walk forward", 1.0), 10)
        assert kinds(evs) == ["accepted", "preempted"], kinds(evs)
        assert "no latent token after 0.001 s: generator starved" in evs[-1].reason
        d.client.spin(1.0)  # its tokens arrive meanwhile and must not start a motion
        s = d.client.status()
        assert s.state_name == "IDLE" and not s.prompt_id
        assert d.stop() == 0
