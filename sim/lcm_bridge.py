"""``rgd sim``: the G1 low level served over LCM, as a real G1 would serve it.

Each iteration, at its absolute deadline: publish the state of the current sim time, apply
commands whose latency has elapsed, step physics one low-level tick. Commands are received
while waiting for the deadline (select on the LCM file descriptor), each stamped on arrival,
so the injected latency is measured from when a command really reached the robot.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import sys
import time
from collections import deque
from dataclasses import dataclass, field

import lcm
import numpy as np

from rgd import protocol
from rgd.lcm_codec import decode, encode
from rgd.loop_gc import LoopGc
from rgd.procutil import set_fifo
from rgd.robot import LowCmd, MotorMode
from rgd.stalls import StallRecorder
from rgd.timing import Pacer
from sim.config import SimRunConfig
from sim.g1sim import G1Sim

FALL_HEIGHT_M = 0.45
FALL_TILT_RAD = 1.0


def now_us() -> int:
    return time.time_ns() // 1000


def _pct(values, qs=(50, 99)) -> dict[str, float]:
    if len(values) == 0:
        return {"n": 0}
    a = np.fromiter(values, float)
    out = {f"p{q}": round(float(np.percentile(a, q)), 3) for q in qs}
    out.update(min=round(float(a.min()), 3), max=round(float(a.max()), 3), n=int(a.size))
    return out


@dataclass
class BridgeStats:
    published: int = 0
    # publish -> applied, on the sender's clock (ms)
    latency_ms: deque = field(default_factory=lambda: deque(maxlen=20_000))
    # receipt -> applied: the injected delay as realised (ms)
    injected_ms: deque = field(default_factory=lambda: deque(maxlen=20_000))
    # our state published -> command computed from it applied (ms)
    loop_ms: deque = field(default_factory=lambda: deque(maxlen=20_000))
    pelvis_min: float = float("inf")
    tilt_max: float = 0.0


class SimBridge:
    """Owns a ``G1Sim`` and an LCM handle; ``run()`` serves until duration or signal."""

    def __init__(self, cfg: SimRunConfig, lc: lcm.LCM | None = None):
        self.cfg = cfg
        self.sim = G1Sim(cfg.sim)
        self.lc = lc or protocol.open_lcm(cfg.lcm_url)
        self.lc.subscribe(protocol.LOWCMD, self._on_cmd)
        self.stats = BridgeStats()
        self.stop = False
        self._t0 = time.monotonic()
        self._state_pub_us = np.zeros(4096, dtype=np.int64)
        self._state_pub_seq = np.full(4096, -1, dtype=np.int64)
        self._last_applied_seq: int | None = None
        self._applied_wall_us = 0
        # stalls of 10+ ticks: on the CPU, in the run queue or blocked (see rgd.stalls)
        self.stalls = StallRecorder(cfg.sim.tick_dt, factor=10.0)
        self._truth_every = (
            max(1, round(cfg.sim.lowlevel_hz / cfg.truth_hz)) if cfg.truth_hz > 0 else 0
        )

    # ------------------------------------------------------------------ receive
    def _rx_sim_time(self) -> float:
        if self.cfg.paced:
            return time.monotonic() - self._t0
        return self.sim.time

    def _on_cmd(self, channel: str, data: bytes) -> None:
        try:
            cmd = decode(data, LowCmd)
        except ValueError:
            self.sim.note_undecodable()
            return
        self.sim.submit(cmd, rx_time=self._rx_sim_time())

    def _handle(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for LCM traffic and handle whatever arrives."""
        fd = self.lc.fileno()
        ready, _, _ = select.select([fd], [], [], max(0.0, timeout))
        while ready:
            self.lc.handle()
            ready, _, _ = select.select([fd], [], [], 0.0)

    # ------------------------------------------------------------------ publish
    def _publish_state(self, wall_us: int) -> None:
        st = self.sim.read_state()
        st.seq = self.stats.published
        st.utime = wall_us
        if self.sim.applied is not None:
            st.cmd_applied_utime = self._applied_wall_us
        self.lc.publish(protocol.LOWSTATE, encode(st))
        slot = st.seq % self._state_pub_us.size
        self._state_pub_us[slot] = wall_us
        self._state_pub_seq[slot] = st.seq
        self.stats.published += 1
        if self._truth_every and self.sim.tick % self._truth_every == 0:
            tr = self.sim.truth()
            tr.utime = wall_us
            tr.seq = st.seq
            self.lc.publish(protocol.SIM_TRUTH, encode(tr))

    def _note_applied(self, wall_us: int) -> None:
        ap = self.sim.applied
        if ap is None or ap.seq == self._last_applied_seq:
            return
        self._last_applied_seq = ap.seq
        self._applied_wall_us = wall_us
        s = self.stats
        if ap.utime > 0:
            s.latency_ms.append((wall_us - ap.utime) / 1e3)
        s.injected_ms.append((ap.applied_at - ap.received_at) * 1e3)
        slot = ap.state_seq % self._state_pub_us.size
        if ap.state_seq >= 0 and self._state_pub_seq[slot] == ap.state_seq:
            s.loop_ms.append((wall_us - self._state_pub_us[slot]) / 1e3)

    # ------------------------------------------------------------------ loop
    def tick(self, wall_us: int) -> None:
        self._publish_state(wall_us)
        self.sim.step()
        self._note_applied(wall_us)
        s = self.stats
        s.pelvis_min = min(s.pelvis_min, self.sim.pelvis_height())
        s.tilt_max = max(s.tilt_max, self.sim.tilt())

    def run(self) -> dict:
        cfg = self.cfg
        n_ticks = round(cfg.duration_s * cfg.sim.lowlevel_hz) if cfg.duration_s else None
        pacer = Pacer(cfg.sim.tick_dt, catch_up=True) if cfg.paced else None
        # sim time 0 is stepped at the pacer's first deadline, one tick after its start
        self._t0 = pacer.start + cfg.sim.tick_dt if pacer else time.monotonic()
        viewer = self._open_viewer() if cfg.viewer else None
        status = StatusLine(enabled=cfg.status_line)
        wall0 = time.monotonic()
        with _stop_on_signals(self), LoopGc(every=250) as loop_gc:
            try:
                while not self.stop and (n_ticks is None or self.sim.tick < n_ticks):
                    if pacer:
                        pacer.wait(self._handle)
                    else:
                        self._handle(0.0)
                    if pacer:
                        self.stalls.mark(time.monotonic())
                    self.tick(now_us())
                    if viewer is not None and self.sim.tick % 16 == 0:
                        if not viewer.is_running():
                            break
                        viewer.sync()
                    status.maybe_print(self)
                    if pacer:
                        loop_gc.idle(pacer)
            finally:
                if viewer is not None:
                    viewer.close()
                status.finish()
        return self.summary(time.monotonic() - wall0, pacer)

    def _open_viewer(self):
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            print("rgd sim: --viewer needs a display; running headless", file=sys.stderr)
            return None
        import mujoco.viewer

        return mujoco.viewer.launch_passive(self.sim.model, self.sim.data)

    def summary(self, wall_s: float, pacer: Pacer | None) -> dict:
        s, sim = self.stats, self.sim
        link = sim.link
        out = {
            "sim_time_s": round(sim.time, 4),
            "wall_time_s": round(wall_s, 4),
            "rtf": round(sim.time / wall_s, 3) if wall_s > 0 else None,
            "paced": self.cfg.paced,
            "state_published": s.published,
            "state_rate_hz": round(s.published / wall_s, 2) if wall_s > 0 else None,
            "pelvis_height_min": round(s.pelvis_min, 4),
            "tilt_max_rad": round(s.tilt_max, 4),
            "fell": bool(s.pelvis_min < FALL_HEIGHT_M or s.tilt_max > FALL_TILT_RAD),
            "motor_mode": MotorMode(sim.motor_mode).name.lower(),
            "commands": {
                "received": link.received,
                "applied": link.applied,
                "rejected": link.rejected,
                "rejected_by_reason": dict(link.by_reason),
                "dropped": link.dropped,
                "undecodable": link.undecodable,
            },
            "latency_ms": _pct(s.latency_ms),
            "injected_delay_ms": _pct(s.injected_ms, (10, 50, 90, 99)),
            "state_to_applied_ms": _pct(s.loop_ms),
        }
        if pacer is not None:
            out["period_error_p50_ms"] = round(pacer.stats.percentile_ms(50), 4)
            out["period_error_p99_ms"] = round(pacer.stats.percentile_ms(99), 4)
            out["period_error_max_ms"] = round(pacer.stats.percentile_ms(100), 4)
            out["late_ticks"] = pacer.stats.missed
            out["stalls"] = self.stalls.summary()
        return out


class StatusLine:
    """A one-line live status on stderr (redrawn on a terminal, every 5 s otherwise)."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.every = 0.25 if self.tty else 5.0
        self.t_last = time.monotonic()
        self.n_last = 0
        self.printed = False

    def maybe_print(self, b: SimBridge) -> None:
        now = time.monotonic()
        if not self.enabled or now - self.t_last < self.every:
            return
        rate = (b.stats.published - self.n_last) / (now - self.t_last)
        self.t_last, self.n_last = now, b.stats.published
        lat = _pct(list(b.stats.latency_ms)[-500:])
        link = b.sim.link
        line = (
            f"t={b.sim.time:7.2f}s state {rate:6.1f} Hz | cmd rx {link.received} "
            f"rej {link.rejected} drop {link.dropped} | lat p50 {lat.get('p50', 0):5.1f} "
            f"p99 {lat.get('p99', 0):5.1f} ms | motors {MotorMode(b.sim.motor_mode).name:7s} "
            f"| pelvis {b.sim.pelvis_height():.3f} m"
        )
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        sys.stderr.flush()
        self.printed = True

    def finish(self) -> None:
        if self.printed and self.tty:
            sys.stderr.write("\n")


@contextlib.contextmanager
def _stop_on_signals(target):
    """SIGINT/SIGTERM end the loop cleanly (summary printed, sockets closed)."""

    def handler(signum, frame):
        target.stop = True

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_sim(cfg: SimRunConfig) -> dict:
    """Serve the simulated G1 over LCM; returns the summary printed by ``rgd sim --json``."""
    note = set_fifo(cfg.rt_priority) if cfg.rt_priority is not None else "SCHED_OTHER"
    return {**SimBridge(cfg).run(), "scheduling": note}


def format_summary(summary: dict) -> str:
    return json.dumps(summary, sort_keys=False)
