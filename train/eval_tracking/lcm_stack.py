"""Tracking through the full stack: ``rgd serve --sim`` (``rgd sim`` with its 18-30 ms
command latency as a child) over LCM, each clip driven from its caption and duration as
``rgd prompt "CAPTION" --duration T --seed S`` drives it (S = seed + clip index, the
in-process evaluation's generation seed, so both see the same motion).

An explicit-reference student's session runs ``rgd serve --pipeline explicit`` (decode,
retarget, track). One session (sim + daemon, ``rgd.daemon.harness.DaemonProcess``) runs
clips one after the other while it is healthy; a session whose robot fell or faulted is
stopped and the next clip gets a fresh one. The daemon's session log holds every message;
from it, per clip: the ``started`` event's time t0, then per reference frame k (50 Hz) the
privileged sim truth (``G1_SIM_TRUTH``: pelvis pose, key bodies) and the measured joints
(``G1_LOWSTATE``) nearest to t0 + k / 50 s, and the daemon's commands (``G1_LOWCMD``,
one per tick) from t0 on. The reference is moved to where the robot stood
at t0 (``report.align_reference``) and compared frame by frame.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from lcm_types import lowcmd_t
from policies.manifest import read_manifest
from rgd import protocol
from rgd.daemon.client import EVENT_NAMES
from rgd.daemon.harness import DaemonProcess, wait_prompt_end
from rgd.daemon.replay import read_log
from rgd.machine_probe import cpu_times, steal_pct
from sim.g1_facts import NUM_JOINTS
from train.envs.motion_lib import MotionLibrary
from train.eval_tracking.report import align_reference
from train.student.latents import clip_prompt

FPS = 50.0
START_ATTEMPTS = 3  # sessions tried before a clip's run gives up


def _nearest(stamps: np.ndarray, t: np.ndarray) -> np.ndarray:
    i = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
    return np.where(np.abs(stamps[i - 1] - t) <= np.abs(stamps[i] - t), i - 1, i)


def session_records(log: Path, runs: list[dict], lib: MotionLibrary) -> dict[int, dict]:
    """Records of the clips ``runs`` (``clip``, ``t0_us``) from one session log."""
    s = read_log(log)
    truth, states = s.of(protocol.SIM_TRUTH), s.of(protocol.LOWSTATE)
    if not truth or not states:
        raise RuntimeError(f"{log}: no sim truth or low state recorded")
    cmds = [m for m in s.of(protocol.LOWCMD) if m.mode == lowcmd_t.MODE_NORMAL]
    tt = np.array([m.utime for m in truth], dtype=np.float64)
    ts = np.array([m.utime for m in states], dtype=np.float64)
    tc = np.array([m.utime for m in cmds], dtype=np.float64)
    out = {}
    for run in runs:
        c = run["clip"]
        n, g = int(lib.length[c]), lib.start[c] + np.arange(int(lib.length[c]))
        t = run["t0_us"] + np.arange(n) * 1e6 / FPS
        it, ist = _nearest(tt, t), _nearest(ts, t)
        r = {
            "q": np.array([states[i].q for i in ist]), "q_ref": lib.joint_pos[g],
            "kp": np.array([truth[i].keybody_pos for i in it]), "kp_ref": lib.keybody_pos[g],
            "root": np.array([truth[i].root_pos for i in it]), "root_ref": lib.root_pos[g],
            "quat": np.array([truth[i].root_quat for i in it]), "quat_ref": lib.root_quat[g],
        }  # fmt: skip
        first = int(np.searchsorted(tc, run["t0_us"]))  # the daemon sends one per tick
        r["q_des"] = np.array([m.q for m in cmds[first : first + n - 1]]).reshape(-1, NUM_JOINTS)
        out[c] = align_reference(r)
    return out


def serve_args(cfg) -> tuple[str, ...]:
    """``rgd serve``'s options for this evaluation: the explicit pipeline for a reference
    student, and ``--seed``, the seed of the daemon's idle latent (each prompt carries its
    own, ``seed + clip``, as in-process)."""
    explicit = read_manifest(Path(cfg.artifacts)).student.condition == "reference"
    pipe = ("--pipeline", "explicit", "--retarget", cfg.retarget) if explicit else ()
    return (*pipe, "--seed", str(cfg.seed))


class _Session:
    def __init__(self, cfg, log_dir: Path):
        # on the gantry (a test rig), as in the end-to-end tests, a 0.5 s motor timeout keeps a
        # CPU-starved machine from tripping the robot's command timeout
        sim_args = ("--gantry", "--motor-timeout", "0.5") if cfg.gantry else ()
        self.log_dir = log_dir
        self.d = DaemonProcess(cfg.artifacts, cfg.lcm_url, log_dir, serve_args(cfg),
                               sim_args=sim_args)  # fmt: skip
        self.d.__enter__()
        self.runs: list[dict] = []
        try:
            self.d.wait_state("IDLE", timeout=cfg.timeout_s)
        except BaseException:
            self.d.stop()
            raise

    def healthy(self) -> bool:
        try:
            st = self.d.client.status()
        except Exception:
            return False
        return st.state_name == "IDLE"

    def close(self) -> Path:
        self.d.stop()
        return self.d.log_file()

    def loop_figures(self) -> tuple[int, int]:
        """(ticks, missed deadlines) of this session's daemon loop (0, 0 if it left none)."""
        try:
            s = self.d.summary()
        except (OSError, ValueError):
            return 0, 0
        return int(s.get("ticks", 0)), int(s.get("missed_deadlines", 0))


def run_through_lcm(
    lib: MotionLibrary, motions, cfg, log_root: Path, echo=lambda m: None
) -> tuple[dict[int, dict], dict[int, str], dict]:
    """Records of every clip of ``lib`` tracked through LCM, the clips that did not run
    (rejected or never started) with the reason, and the machine's conditions (``host``)."""
    records: dict[int, dict] = {}
    missing: dict[int, str] = {}
    sess: _Session | None = None
    k = 0
    loop = [0, 0]  # ticks, missed deadlines over every session
    cpu0 = cpu_times()

    def close(s: _Session) -> None:
        log = s.close()
        for i, v in enumerate(s.loop_figures()):
            loop[i] += v
        if s.runs:
            records.update(session_records(log, s.runs, lib))

    try:
        for c, m in enumerate(motions):
            for attempt in range(START_ATTEMPTS):
                if sess is not None:
                    break
                try:
                    sess = _Session(cfg, log_root / f"session_{k:03d}")
                except (TimeoutError, RuntimeError) as e:  # e.g. a stale-state fault on a busy
                    if attempt == START_ATTEMPTS - 1:  # machine before IDLE: a fresh session
                        raise
                    echo(f"session {k} did not reach IDLE ({e}); starting another")
                finally:
                    k += 1
            text, dur = clip_prompt(m)  # as in-process: the same latents
            echo(f"clip {c + 1}/{len(motions)} {m.name}: {text!r} ({dur:.1f} s)")
            pid = sess.d.client.send_prompt(text, dur, seed=cfg.seed + c)
            evs = wait_prompt_end(sess.d.client, pid, dur + cfg.timeout_s)
            started = [e for e in evs if e.kind == 2]
            if started:
                sess.runs.append({"clip": c, "t0_us": float(started[0].utime)})
            else:
                reasons = [f"{EVENT_NAMES.get(e.kind, '?')}: {e.reason}" for e in evs]
                missing[c] = "; ".join(reasons) or "no prompt events"
            sess.d.client.spin(0.3)
            if not sess.healthy():
                close(sess)
                sess = None
                time.sleep(0.5)
    finally:
        if sess is not None:
            close(sess)
    return records, missing, host_conditions(cpu0, cpu_times(), *loop)


def host_conditions(cpu0: dict | None, cpu1: dict | None, ticks: int, missed: int) -> dict:
    """What the machine did to the real-time stack while it ran: a through-LCM figure from
    a run with CPU time stolen by the hypervisor, or with loop deadlines missed, is not
    comparable with one from a quiet machine."""
    return {
        "cpu_steal_pct": steal_pct(cpu0, cpu1),
        "daemon_ticks": ticks,
        "daemon_missed_deadlines": missed,
        "daemon_missed_pct": round(100.0 * missed / ticks, 2) if ticks else None,
    }
