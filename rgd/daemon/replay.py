"""Read a session's LCM event log: summary, plot, and a video rendered from the recorded
robot state (``rgd replay``; ``rgd demo`` uses it to write its MP4)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import lcm
import numpy as np

import lcm_types as T
from rgd import protocol
from rgd.lcm_codec import try_decode

DECODERS = {
    protocol.LOWSTATE: T.lowstate_t,
    protocol.LOWCMD: T.lowcmd_t,
    protocol.SIM_TRUTH: T.sim_truth_t,
    protocol.STATUS: T.status_t,
    protocol.PROMPT: T.prompt_t,
    protocol.PROMPT_EVENT: T.prompt_event_t,
    protocol.CONTROL: T.control_t,
}


@dataclass
class Session:
    """Decoded messages of one log, by channel, with log timestamps (µs)."""

    path: Path
    counts: Counter = field(default_factory=Counter)
    undecodable: Counter = field(default_factory=Counter)
    msgs: dict[str, list] = field(default_factory=dict)
    stamps: dict[str, list[int]] = field(default_factory=dict)

    def of(self, channel: str) -> list:
        return self.msgs.get(channel, [])

    def between(self, start_us: int | None = None, stop_us: int | None = None) -> Session:
        """The messages logged in [``start_us``, ``stop_us``), either end open when None
        (e.g. up to the moment a tool asked the daemon to stop: its exit sends damping and
        the robot goes limp after that)."""
        out = Session(self.path, undecodable=Counter(self.undecodable))
        for ch, stamps in self.stamps.items():
            t = np.asarray(stamps)
            lo = 0 if start_us is None else int(np.searchsorted(t, start_us))
            hi = len(stamps) if stop_us is None else int(np.searchsorted(t, stop_us))
            out.msgs[ch], out.stamps[ch] = self.msgs[ch][lo:hi], stamps[lo:hi]
            out.counts[ch] = len(out.stamps[ch])
        return out

    def before(self, stamp_us: int) -> Session:
        return self.between(None, stamp_us)

    def first_stamp(self, channel: str) -> int | None:
        stamps = self.stamps.get(channel)
        return stamps[0] if stamps else None


def read_log(path: str | Path) -> Session:
    s = Session(Path(path))
    log = lcm.EventLog(str(path), "r")
    for ev in log:
        s.counts[ev.channel] += 1
        cls = DECODERS.get(ev.channel)
        if cls is None:
            continue
        m = try_decode(cls, ev.data)
        if m is None:
            s.undecodable[ev.channel] += 1
            continue
        s.msgs.setdefault(ev.channel, []).append(m)
        s.stamps.setdefault(ev.channel, []).append(ev.timestamp)
    log.close()
    return s


def _pct(a: np.ndarray) -> dict:
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50": round(float(np.percentile(a, 50)), 3),
        "p99": round(float(np.percentile(a, 99)), 3),
        "max": round(float(a.max()), 3),
    }


def latency_ms(s: Session) -> np.ndarray:
    """Command publish -> applied on the robot, per command the robot reported applying."""
    sent = {m.seq: m.utime for m in s.of(protocol.LOWCMD)}
    applied: dict[int, int] = {}
    for st in s.of(protocol.LOWSTATE):
        if st.cmd_applied_seq in sent and st.cmd_applied_seq not in applied:
            applied[st.cmd_applied_seq] = st.cmd_applied_utime
    return np.array([(applied[k] - sent[k]) / 1e3 for k in applied])


def state_to_applied_ms(s: Session) -> np.ndarray:
    """Lowstate published -> the command computed from it applied (the full loop)."""
    state_t = {m.seq: m.utime for m in s.of(protocol.LOWSTATE)}
    cmds = {m.seq: m.state_seq for m in s.of(protocol.LOWCMD)}
    out, seen = [], set()
    for st in s.of(protocol.LOWSTATE):
        k = st.cmd_applied_seq
        if k in cmds and k not in seen and cmds[k] in state_t:
            seen.add(k)
            out.append((st.cmd_applied_utime - state_t[cmds[k]]) / 1e3)
    return np.array(out)


def summarize(s: Session) -> dict:
    cmd_t = np.array([m.utime for m in s.of(protocol.LOWCMD)], dtype=np.float64)
    st_t = np.array([m.utime for m in s.of(protocol.LOWSTATE)], dtype=np.float64)
    dur = (
        (max(map(max, s.stamps.values())) - min(map(min, s.stamps.values()))) / 1e6
        if s.stamps
        else 0.0
    )
    statuses = s.of(protocol.STATUS)
    transitions, faults = [], []
    last_tr, last_fault = "", ""
    for m in statuses:
        if m.last_transition and m.last_transition != last_tr:
            transitions.append(m.last_transition)
            last_tr = m.last_transition
        if m.fault_reason and m.fault_reason != last_fault:
            faults.append(m.fault_reason)
        last_fault = m.fault_reason
    periods = np.diff(cmd_t) / 1e3
    truth = s.of(protocol.SIM_TRUTH)
    out = {
        "log": str(s.path),
        "duration_s": round(dur, 3),
        "messages": dict(s.counts),
        "undecodable": dict(s.undecodable),
        "state_rate_hz": round(len(st_t) / dur, 2) if dur else 0.0,
        "command_rate_hz": round(len(cmd_t) / dur, 2) if dur else 0.0,
        "command_period_ms": _pct(periods),
        "latency_ms": _pct(latency_ms(s)),
        "state_to_applied_ms": _pct(state_to_applied_ms(s)),
        "transitions": transitions,
        "faults": faults,
        "deadline_misses": statuses[-1].deadline_misses if statuses else None,
        "jitter_p99_ms_max": round(max((m.jitter_p99_ms for m in statuses), default=0.0), 4),
        "prompt_events": Counter(_event_name(e.kind) for e in s.of(protocol.PROMPT_EVENT)),
    }
    if truth:
        z = np.array([m.root_pos[2] for m in truth])
        out["pelvis_height_min"] = round(float(z.min()), 4)
    return out


def _event_name(kind: int) -> str:
    from rgd.daemon.client import EVENT_NAMES

    return EVENT_NAMES.get(kind, str(kind))


def plot(s: Session, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    periods = np.diff([m.utime for m in s.of(protocol.LOWCMD)]) / 1e3
    ax[0, 0].hist(periods, bins=60, color="tab:blue")
    ax[0, 0].set(title="command period", xlabel="ms", ylabel="count")
    lat = latency_ms(s)
    ax[0, 1].hist(lat, bins=40, color="tab:orange")
    ax[0, 1].set(title="command publish -> applied (incl. injected latency)", xlabel="ms")
    statuses = s.of(protocol.STATUS)
    if statuses:
        t0 = statuses[0].utime
        ax[1, 0].step(
            [(m.utime - t0) / 1e6 for m in statuses], [m.state for m in statuses], where="post"
        )
        ax[1, 0].set(
            title="daemon state",
            xlabel="s",
            yticks=range(5),
            yticklabels=["WAIT", "STAND", "IDLE", "EXEC", "DAMP"],
        )
    truth = s.of(protocol.SIM_TRUTH)
    if truth:
        t0 = truth[0].utime
        ax[1, 1].plot([(m.utime - t0) / 1e6 for m in truth], [m.root_pos[2] for m in truth])
        ax[1, 1].set(title="pelvis height (sim truth)", xlabel="s", ylabel="m")
    fig.tight_layout()
    p = Path(out)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


def render_video(
    s: Session, out: str | Path, fps: float = 25.0, width: int = 480, height: int = 360
) -> Path:
    """Kinematic replay of the recorded robot (truth root pose + measured joints) to MP4."""
    import mujoco

    from sim.g1_model import build_g1_model, index_model
    from sim.render import Renderer, VideoWriter

    truth = s.of(protocol.SIM_TRUTH)
    states = s.of(protocol.LOWSTATE)
    if not truth or not states:
        raise ValueError(f"{s.path}: no {protocol.SIM_TRUTH}/{protocol.LOWSTATE} to render")
    st_utime = np.array([m.utime for m in states])
    model = build_g1_model()
    data = mujoco.MjData(model)
    idx = index_model(model)
    t0 = truth[0].utime
    next_t = 0.0
    with Renderer(model, width, height) as r, VideoWriter(out, fps=fps) as v:
        for tr in truth:
            t = (tr.utime - t0) / 1e6
            if t + 1e-9 < next_t:
                continue
            next_t += 1.0 / fps
            k = min(int(np.searchsorted(st_utime, tr.utime)), len(states) - 1)
            data.qpos[0:3] = tr.root_pos
            data.qpos[3:7] = tr.root_quat
            data.qpos[idx.qpos_adr] = states[k].q
            mujoco.mj_forward(model, data)
            v.add(r.frame(data))
    return Path(out)
