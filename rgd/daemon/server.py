"""``rgd serve``: the fixed-rate LCM control loop around ``Controller``.

Per tick, at its absolute deadline: operator commands, new prompts, generator results, one
controller step, telemetry. The loop process runs torch on one thread, warms the student up
at load, keeps the garbage collector out of the loop, can pin itself to a CPU and ask for
SCHED_FIFO, and on every exit path sends a burst of damping commands before it lets go.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

import lcm_types as T
from policies.manifest import untrained_parts
from rgd import protocol
from rgd.daemon import console
from rgd.daemon.config import ServeConfig
from rgd.daemon.console import log
from rgd.daemon.controller import Controller, ControlSpec, Mode, Motion
from rgd.daemon.eventlog import EventLogWriter
from rgd.daemon.generator_worker import GeneratorWorker, GenRequest
from rgd.daemon.link import LcmLink, commanding_controller, new_source_id
from rgd.daemon.prompts import PromptGate, PromptRejected
from rgd.daemon.ticklog import TickLog
from rgd.loop_gc import LoopGc
from rgd.procutil import die_with_parent, set_fifo
from rgd.stalls import StallRecorder
from rgd.timing import Pacer

EVENT_KINDS = {
    "accepted": T.prompt_event_t.ACCEPTED,
    "rejected": T.prompt_event_t.REJECTED,
    "started": T.prompt_event_t.STARTED,
    "finished": T.prompt_event_t.FINISHED,
    "preempted": T.prompt_event_t.PREEMPTED,
}


class StartupError(RuntimeError):
    """The daemon refuses to start (one-line reason, exit code 1 or 2)."""

    def __init__(self, msg: str, code: int = 1):
        super().__init__(msg)
        self.code = code


def realtime_hygiene(cfg: ServeConfig) -> list[str]:
    """One torch thread, optional CPU pinning and SCHED_FIFO; returns what was applied."""
    import torch

    torch.set_num_threads(1)
    notes = ["torch threads 1"]
    if cfg.cpu is not None:
        try:
            os.sched_setaffinity(0, {cfg.cpu})
            notes.append(f"pinned to cpu {cfg.cpu}")
        except (OSError, AttributeError) as e:
            notes.append(f"cpu pinning not permitted ({e})")
    if cfg.rt_priority is not None:
        notes.append(set_fifo(cfg.rt_priority))
    return notes


def precheck(cfg: ServeConfig) -> None:
    """Manifest fields and file hashes, before anything starts (no TorchScript loaded yet),
    so a missing or corrupt artifact stops start-up with one line naming the field."""
    from policies.manifest import ArtifactError, check_files, check_manifest, read_manifest

    path = Path(cfg.artifacts)
    try:
        if not path.is_dir():
            raise ArtifactError(f"no such directory {path}")
        m = read_manifest(path)
        check_manifest(m)
        check_files(m, path)
    except (ArtifactError, OSError) as e:
        raise StartupError(f"cannot load artifact {cfg.artifacts}: {e}", code=2) from None
    why = pipeline_mismatch(cfg.pipeline, m)
    if why:
        raise StartupError(f"cannot run --pipeline {cfg.pipeline} on {cfg.artifacts}: {why}", 2)


def refuse_beside_another_controller(cfg: ServeConfig) -> None:
    """Listen before the Daemon exists (no torch import, no sim, no thread): two controllers
    on one robot would fight over its motors. Also where a bad LCM URL is found."""
    try:
        other = commanding_controller(cfg.lcm_url, cfg.startup_listen_s)
    except protocol.LcmUrlError as e:
        raise StartupError(str(e), code=2) from None
    if other is not None:
        raise StartupError(
            f"another controller (source {other:x}) is already commanding "
            f"{protocol.LOWCMD} on {cfg.lcm_url}; refusing to start"
        )


def pipeline_mismatch(pipeline: str, m) -> str | None:
    """Why an artifact cannot serve ``pipeline`` (None when it can): the explicit pipeline
    needs an explicit-reference student (``manifest.student.condition == "reference"``) and a
    HumanML3D decoder; the latent pipeline a latent-conditioned student."""
    kind, cond = m.student.kind, m.student.condition
    if pipeline == "explicit":
        if cond != "reference":
            return (
                f"manifest.student.kind is {kind!r} (condition {cond!r}); the explicit "
                "pipeline needs an explicit-reference student (condition 'reference')"
            )
        if m.decoder is None:
            return "manifest.decoder is missing; the explicit pipeline decodes the latents"
        if m.decoder.feature_dim != 263:
            return (
                f"manifest.decoder.feature_dim is {m.decoder.feature_dim}; the explicit "
                "pipeline converts HumanML3D features (263) to joints"
            )
    elif cond != "latent":
        return (
            f"manifest.student.kind is {kind!r} (condition {cond!r}); the latent pipeline "
            "needs a latent-conditioned student (use --pipeline explicit)"
        )
    return None


def load(cfg: ServeConfig):
    from policies.artifact import ArtifactError, load_artifact

    try:
        return load_artifact(cfg.artifacts)
    except (ArtifactError, FileNotFoundError, OSError) as e:
        raise StartupError(f"cannot load artifact {cfg.artifacts}: {e}", code=2) from None


@dataclass
class Telemetry:
    last_status: float = -1.0
    status_seq: int = 0
    rate_window: tuple[float, int] = (0.0, 0)
    loop_rate_hz: float = 0.0


class Daemon:
    """Owns the link, controller, generator worker, event log and the optional sim child."""

    def __init__(self, cfg: ServeConfig):
        self.cfg = cfg
        # before any thread exists: threads inherit the policy of the thread that starts
        # them, and a SCHED_OTHER thread holding the GIL would stall a SCHED_FIFO loop
        # whenever other processes had its core (priority inversion)
        self.rt_notes = realtime_hygiene(cfg)
        self.stop_requested = False
        self.exit_reason = ""
        self.art = None
        self.spec: ControlSpec | None = None
        self.source_id = new_source_id()
        self.log_dir = Path(cfg.log_dir) if cfg.log_dir else None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.writer = EventLogWriter(self.log_dir / f"rgd-{stamp}.lcmlog" if self.log_dir else None)
        self.ticks = TickLog()
        self.stalls = StallRecorder(cfg.period, factor=2.5)
        self.gc = LoopGc(every=50)
        self.gate = PromptGate(
            cfg.prompt_max_chars,
            cfg.prompt_rate_hz,
            cfg.prompt_burst,
            cfg.queue_size,
            cfg.max_duration_s,
        )
        self.telemetry = Telemetry()
        self.generator_state = "loading"
        self.sim_proc: subprocess.Popen | None = None
        self._sim_out = None
        self.worker: GeneratorWorker | None = None
        self.link: LcmLink | None = None
        self.ctrl: Controller | None = None
        self.prompts: dict[str, object] = {}

    # ------------------------------------------------------------------ Events sink
    def transition(self, old: Mode, new: Mode, reason: str) -> None:
        log(f"{old.name} -> {new.name}: {reason}")
        now = time.monotonic()
        if new == Mode.DAMP:  # prompts still being generated end too: none starts after reset
            for pid, p in list(self.prompts.items()):
                self.prompts.pop(pid)
                since_ms = (now - p.rx_time) * 1e3
                self._event("preempted", pid, f"fault: {reason}", since_ms, seed=p.seed)
                log(f"prompt {pid} preempted: fault: {reason}")
        self.publish_status(now)

    def prompt(self, kind: str, motion: Motion, reason: str, now: float) -> None:
        p = motion.prompt
        if p is None:
            return
        if kind in ("finished", "preempted"):
            self.prompts.pop(p.id, None)
        self._event(
            kind,
            p.id,
            reason,
            (now - p.rx_time) * 1e3,
            motion.first_token_ms,
            motion.full_latent_ms,
            len(motion.tokens) / self.spec.token_hz,
            motion.stages_first if kind == "started" else motion.stages,
            seed=p.seed,
        )
        log(f"prompt {p.id} {kind}{': ' + reason if reason else ''}")

    def _event(
        self,
        kind: str,
        pid: str,
        reason: str,
        since_ms: float,
        first_ms: float = -1.0,
        full_ms: float = -1.0,
        motion_s: float = -1.0,
        stages: dict | None = None,
        seed: int | None = None,
    ) -> None:
        ev = T.prompt_event_t()
        ev.utime = time.time_ns() // 1000
        ev.id, ev.kind, ev.reason = pid, EVENT_KINDS[kind], reason
        ev.since_prompt_ms, ev.first_token_ms, ev.full_latent_ms = since_ms, first_ms, full_ms
        ev.motion_s = motion_s
        ev.pipeline = self.cfg.pipeline
        st = stages or {}
        ev.text_ms = float(st.get("text", -1.0))
        ev.generate_ms = float(st.get("generate", -1.0))
        ev.decode_ms = float(st.get("decode", -1.0))
        ev.retarget_ms = float(st.get("retarget", -1.0))
        ev.seed = -1 if seed is None else seed
        self.link.publish_msg(protocol.PROMPT_EVENT, ev)

    # ------------------------------------------------------------------ start / stop
    def start(self) -> None:
        cfg = self.cfg
        for note in self.rt_notes:
            log(note)
        if cfg.sim:
            self._start_sim()
        self.link = LcmLink(cfg.lcm_url, self.source_id, log=self.writer.write)
        self.art = load(cfg)
        self.spec = ControlSpec.from_manifest(self.art.manifest)
        idle = GenRequest(
            "__idle__", cfg.idle_prompt, cfg.idle_duration_s, cfg.seed, time.monotonic()
        )
        self.worker = GeneratorWorker(
            cfg.artifacts, idle, cfg.generator_nice, cfg.pipeline, cfg.retarget, cfg.generator_sched
        )
        self.ctrl = Controller(
            self.art.student, self.spec, cfg, self.link, self, link_fault=self._link_fault
        )
        log(
            f"artifact {self.art.manifest.name!r}, pipeline {cfg.pipeline}"
            + (f" (retarget {cfg.retarget})" if cfg.pipeline == "explicit" else "")
            + f", {cfg.rate_hz:g} Hz, source {self.source_id:x}, "
            f"lcm {cfg.lcm_url}, log {self.writer.path or 'off'}"
        )
        if untrained := untrained_parts(self.art.manifest):
            log(
                f"WARNING: artifact {self.art.manifest.name!r} has untrained "
                f"{', '.join(untrained)} (placeholder weights): prompts will not produce the "
                "motion they ask for"
            )

    def _start_sim(self) -> None:
        out = subprocess.DEVNULL
        if self.log_dir:
            self._sim_out = out = open(self.log_dir / "sim_summary.json", "w")  # noqa: SIM115
        args = [
            sys.executable,
            "-m",
            "rgd.cli",
            "sim",
            "--lcm-url",
            self.cfg.lcm_url,
            "--quiet",
            "--json",
            *self.cfg.sim_args,
        ]
        self.sim_proc = subprocess.Popen(
            args, stdout=out, stderr=subprocess.DEVNULL, text=True, preexec_fn=die_with_parent
        )
        log(f"started rgd sim (pid {self.sim_proc.pid})")

    def _link_fault(self, now: float) -> str | None:
        t = self.link.foreign_cmd_time
        if not np.isnan(t) and now - t < 1.0:
            return f"another controller (source {self.link.foreign_source:x}) on {protocol.LOWCMD}"
        return None

    def shutdown(self, pacer: Pacer | None) -> None:
        if self.ctrl is not None and self.link is not None:
            wait = (lambda: pacer.wait()) if pacer else (lambda: time.sleep(self.cfg.period))
            self.ctrl.damping_burst(self.cfg.safety.damping_burst_ticks, wait)
            self.publish_status(time.monotonic(), final=True)
        if self.worker is not None:
            self.worker.close()
        if self.sim_proc is not None:
            time.sleep(0.05)  # let the sim apply the last damping commands
            self.sim_proc.send_signal(signal.SIGTERM)
            try:
                self.sim_proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.sim_proc.kill()
            if self._sim_out is not None:
                self._sim_out.close()
        if self.link is not None:
            self.link.close()
        self.writer.close()
        if self.log_dir:
            try:
                self.ticks.save(self.log_dir / "ticks.npz")
            except OSError as e:
                log(f"could not write per-tick timings: {e}")

    # ------------------------------------------------------------------ loop
    def run(self) -> dict:
        cfg = self.cfg
        pacer = None
        try:
            self.start()
            with self.gc:
                pacer = Pacer(cfg.period)
                self._loop(pacer)
        finally:
            self.shutdown(pacer)
        return self.summary(pacer)

    def _loop(self, pacer: Pacer) -> None:
        cfg = self.cfg
        t_start = time.monotonic()
        while not self.stop_requested:
            late = pacer.wait()
            now = time.monotonic()
            self.stalls.mark(now)
            t0 = time.perf_counter()
            self._service(now)
            self.ctrl.tick(now)
            self.ticks.add(now, late, self.ctrl, self.worker.generating, time.perf_counter() - t0)
            self._telemetry(now, pacer)
            if cfg.duration_s and now - t_start >= cfg.duration_s:
                self.exit_reason = "duration reached"
                break
            if self._waited_too_long(now, t_start):
                self.exit_reason = "no lowstate"
                break
            self._idle_gc(pacer)

    def _waited_too_long(self, now: float, t_start: float) -> bool:
        t = self.cfg.wait_state_timeout_s
        return bool(
            t
            and self.ctrl.mode == Mode.WAIT_STATE
            and self.ctrl.last_state is None
            and now - t_start > t
        )

    def _idle_gc(self, pacer: Pacer) -> None:
        """Young-generation collection only outside motions, when the period has room."""
        self.gc.idle(pacer, allowed=self.ctrl.mode != Mode.EXECUTE)

    def _service(self, now: float) -> None:
        link = self.link
        while link.controls:
            _, msg = link.controls.popleft()
            self._control(msg, now)
        while link.prompts:
            rx, data = link.prompts.popleft()
            self._admit(rx, data, now)
        for kind, rid, info in self.worker.poll():
            self._worker_result(kind, rid, info, now)
        self._expire_prompts(now)

    def _expire_prompts(self, now: float) -> None:
        """A prompt still without its first token after ``first_token_timeout_s`` ends with
        the reason, instead of waiting forever on a generator that gets no CPU."""
        limit = self.cfg.first_token_timeout_s
        for pid, p in list(self.prompts.items()):
            m = self.ctrl.pending.get(pid)
            if now - p.rx_time > limit and (m is None or len(m.tokens) == 0):
                sched = self.cfg.generator_sched
                hint = " (--generator-sched normal gives it a CPU share)" if sched == "idle" else ""
                self.ctrl.abandon(
                    p, f"no latent token after {limit:g} s: generator starved{hint}", now
                )

    def _control(self, msg, now: float) -> None:
        ctrl = self.ctrl
        if msg.command == T.control_t.ESTOP:
            ctrl.estop(msg.source, now)
        elif msg.command == T.control_t.RESET:
            if not ctrl.reset(now):
                log(f"reset ignored in {ctrl.mode.name}")
        elif msg.command == T.control_t.STOP:
            if not ctrl.stop_motion(now):
                log(f"stop ignored in {ctrl.mode.name}")
        else:
            log(f"unknown control command {msg.command}")
        self.publish_status(now)

    def _admit(self, rx: float, data: bytes, now: float) -> None:
        ctrl = self.ctrl
        refuse = None
        if ctrl.mode == Mode.DAMP:
            refuse = f"robot in damping ({ctrl.fault_reason}); rgd reset first"
        elif self.generator_state.startswith("unavailable"):
            refuse = f"generator {self.generator_state}"
        waiting = sum(
            1 for pid in self.prompts if pid not in ctrl.pending or ctrl.pending[pid].start is None
        )
        try:
            p = self.gate.admit(data, rx, waiting, refuse)
        except PromptRejected as e:
            self._event("rejected", e.prompt_id, e.reason, (now - rx) * 1e3)
            log(f"prompt {e.prompt_id or '?'} rejected: {e.reason}")
            return
        if p.seed is None:
            p = replace(p, seed=self.cfg.seed)
        self.prompts[p.id] = p
        self._event("accepted", p.id, "", (now - rx) * 1e3, seed=p.seed)
        self.worker.request(GenRequest(p.id, p.text, p.duration_s, p.seed, rx))

    def _worker_result(self, kind: str, rid: str, info: dict, now: float) -> None:
        ctrl = self.ctrl
        if kind == "ready":
            ctrl.on_tokens(None, info["tokens"], True, now)
            self.generator_state = "ready"
            log(
                f"generator ready ({self.cfg.pipeline} pipeline); idle motion "
                f"{len(info['tokens'])} rows in {info['ms']:.0f} ms"
            )
            return
        if kind == "fatal":
            self.generator_state = f"unavailable: {info['error']}"
            log(f"generator {self.generator_state}")
            return
        p = self.prompts.get(rid)
        if p is None:
            return
        if kind == "chunk":
            ctrl.on_tokens(
                p,
                info["tokens"],
                False,
                now,
                first_token_ms=info["first_token_ms"],
                stages=info.get("stages"),
            )
        elif kind == "done":
            ctrl.on_tokens(
                p,
                np.zeros((0, self.spec.latent_dim), np.float32),
                True,
                now,
                full_latent_ms=info["full_latent_ms"],
                stages=info.get("stages"),
            )
        elif kind == "abandoned":
            ctrl.abandon(p, info["reason"], now)

    # ------------------------------------------------------------------ telemetry
    def _telemetry(self, now: float, pacer: Pacer) -> None:
        tl = self.telemetry
        t0, n0 = tl.rate_window
        if now - t0 >= 1.0:
            tl.loop_rate_hz = (pacer.stats.ticks - n0) / (now - t0) if t0 else self.cfg.rate_hz
            tl.rate_window = (now, pacer.stats.ticks)
        if now - tl.last_status >= 1.0 / self.cfg.status_hz:
            self.publish_status(now, pacer)

    def publish_status(self, now: float, pacer: Pacer | None = None, final: bool = False) -> None:
        ctrl, tl = self.ctrl, self.telemetry
        if ctrl is None or self.link is None:
            return
        tl.last_status = now
        tl.status_seq += 1
        s = T.status_t()
        s.utime = time.time_ns() // 1000
        s.seq = tl.status_seq
        s.state = int(ctrl.mode)
        s.state_name = ctrl.mode.name
        if ctrl.motion is not None and ctrl.motion.prompt is not None:
            s.prompt_id, s.prompt_text = ctrl.motion.prompt.id, ctrl.motion.prompt.text
        s.loop_rate_hz = tl.loop_rate_hz
        s.jitter_p99_ms = self.ticks.jitter_p99_ms()
        s.deadline_misses = self.ticks.missed if pacer is None else pacer.stats.missed
        self.ticks.missed = s.deadline_misses
        s.ticks = self.ticks.n
        st = ctrl.last_state
        s.state_age_ms = (now - st.rx_time) * 1e3 if st is not None else -1.0
        s.inference_ms = ctrl.timing.infer * 1e3
        s.fault_reason = ctrl.fault_reason
        s.artifact = self.art.manifest.name if self.art else ""
        s.logging = self.writer.status
        s.source_id = self.source_id
        s.last_transition = ctrl.last_transition
        s.transitions = ctrl.transitions
        s.generator = (
            ("generating" if self.worker and self.worker.generating else self.generator_state)
            if not final
            else "stopped"
        )
        s.prompts_accepted, s.prompts_rejected = self.gate.accepted, self.gate.rejected
        self.link.publish_msg(protocol.STATUS, s)

    def summary(self, pacer: Pacer | None) -> dict:
        ctrl = self.ctrl
        out = {
            "exit_reason": self.exit_reason or "signal",
            "state": ctrl.mode.name if ctrl else "not started",
            "fault_reason": ctrl.fault_reason if ctrl else "",
            "ticks": self.ticks.n,
            "missed_deadlines": pacer.stats.missed if pacer else 0,
            "loop_jitter_p99_ms": round(self.ticks.jitter_p99_ms(), 4),
            "logging": self.writer.status,
            "log_file": str(self.writer.path) if self.writer.path else None,
            "events_logged": self.writer.written,
            "prompts_accepted": self.gate.accepted,
            "prompts_rejected": self.gate.rejected,
            "stalls": {"loop": self.stalls.summary()},
        }
        if self.link is not None:
            out["stalls"]["lcm_rx"] = self.link.rx_stalls.summary()
        return out


@contextlib.contextmanager
def stop_on_signals(daemon: Daemon):
    def handler(signum, frame):
        daemon.stop_requested = True
        daemon.exit_reason = signal.Signals(signum).name

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_serve(cfg: ServeConfig) -> int:
    """Serve until a signal or ``duration_s``; returns the process exit code."""
    try:
        precheck(cfg)
        refuse_beside_another_controller(cfg)
    except StartupError as e:
        print(f"rgd serve: {e}", file=sys.stderr)
        return e.code
    daemon = Daemon(cfg)
    with stop_on_signals(daemon):
        try:
            summary = daemon.run()
        except StartupError as e:
            console.close()
            print(f"rgd serve: {e}", file=sys.stderr)
            return e.code
    if cfg.log_dir:
        try:
            cfg.save(Path(cfg.log_dir) / "serve_config.json")
            (Path(cfg.log_dir) / "serve_summary.json").write_text(json.dumps(summary, indent=2))
        except OSError as e:
            log(f"could not write the session summary: {e}")
    log(
        f"exit: {summary['exit_reason']}, {summary['ticks']} ticks, "
        f"{summary['missed_deadlines']} missed deadlines, jitter p99 "
        f"{summary['loop_jitter_p99_ms']:.3f} ms, logging {summary['logging']}"
    )
    console.close()
    return 0
