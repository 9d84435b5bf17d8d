"""The control core: state machine, observation, student inference and command shaping.

``Controller.tick(now)`` does one control step against any ``rgd.robot.Robot`` (the LCM link
in ``rgd serve``, or ``G1Sim`` in-process for evaluation); pacing, LCM and the generator
worker live in ``rgd.daemon.server``. States (values match ``status_t``)::

    WAIT_STATE (no state yet, or the idle latent not generated yet, which is also the sign
    that the generator is ready for prompts: nothing is commanded)
    -> STAND (ramp from the measured pose to home) -> IDLE
    IDLE <-> EXECUTE (a prompt's latents, token chosen by elapsed time)
    any -> DAMP (fault or e-stop; latched until reset, which goes through STAND)

When a motion's tokens are used up, EXECUTE goes on for a settle phase: the student balances
on the idle prompt's latent (or the motion's last token) until the robot is still or for at
most ``settle_max_s``, since a stiff ramp from a robot still moving tips it over.
IDLE then holds the robot with ``idle_control``: ``stand`` ramps from the measured pose to
home and holds it at the stand gains (no student trained to stand for minutes),
``policy`` goes on running the student on the idle prompt's latent, its inputs continuous.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol

import numpy as np

from policies.observation import (
    ACTION_DIM,
    CONTROL_HZ,
    HISTORY_DIM,
    LATENT_DIM,
    REFERENCE_DIM,
    TOKEN_HZ,
    History,
    heading,
    proprio,
)
from rgd.daemon.config import ServeConfig
from rgd.daemon.prompts import Prompt
from rgd.daemon.safety import StateMonitor, shape_q_des
from rgd.robot import CommandLimits, LowCmd, LowState, MotorMode, Reject, Robot, check_command
from sim.g1_facts import G1, G1Facts

IDLE_ID = "__idle__"


class Mode(IntEnum):
    WAIT_STATE = 0
    STAND = 1
    IDLE = 2
    EXECUTE = 3
    DAMP = 4


class Student(Protocol):
    def act(
        self, history: np.ndarray, latent: np.ndarray, noise: np.ndarray | None = None
    ) -> np.ndarray: ...


@dataclass(frozen=True)
class ControlSpec:
    """What the control loop takes from an artifact manifest. ``token_hz`` and
    ``latent_dim`` describe the rows the student is conditioned on: latent tokens (5 Hz, 64)
    or, for an explicit-reference student, reference targets (50 Hz, 69)."""

    kp: np.ndarray
    kd: np.ndarray
    home_q: np.ndarray
    action_scale: float
    token_hz: float = TOKEN_HZ
    latent_dim: int = LATENT_DIM

    @classmethod
    def from_manifest(cls, m) -> ControlSpec:
        explicit = m.student.condition == "reference"
        return cls(
            kp=np.asarray(m.kp, dtype=np.float64),
            kd=np.asarray(m.kd, dtype=np.float64),
            home_q=np.asarray(m.home_q, dtype=np.float64),
            action_scale=float(m.action_scale),
            token_hz=CONTROL_HZ if explicit else float(m.token_hz),
            latent_dim=REFERENCE_DIM if explicit else int(m.latent_dim),
        )


def token_index(elapsed: float, token_hz: float) -> int:
    """The token covering ``elapsed`` seconds of motion (token i covers [i, i+1)/hz).

    The one definition of "which latent token is current": the control loop calls it, and
    the student's training (``train.student.latents``) imports it."""
    return int(math.floor(max(0.0, elapsed) * token_hz + 1e-9))


def token_slot(elapsed: float, token_hz: float, n: int, loop: bool = False) -> int:
    """Row of an ``n``-token sequence used at ``elapsed`` s: looped (the idle latent) or held
    at the last token once the motion's tokens are used up."""
    i = token_index(elapsed, token_hz)
    return i % n if loop else min(i, n - 1)


@dataclass
class Motion:
    """A latent token sequence being executed (tokens may still be streaming in); with the
    explicit pipeline the "tokens" are 50 Hz reference targets."""

    prompt: Prompt | None
    tokens: np.ndarray = field(default_factory=lambda: np.zeros((0, LATENT_DIM), np.float32))
    done: bool = False
    start: float | None = None
    loop: bool = False
    first_token_ms: float = -1.0
    full_latent_ms: float = -1.0
    underruns: int = 0
    still_since: float | None = None  # settle phase: when the robot last became still
    stages_first: dict = field(default_factory=dict)  # stage timings up to the first chunk
    stages: dict = field(default_factory=dict)  # stage timings so far (all, once done)

    @property
    def id(self) -> str:
        return self.prompt.id if self.prompt else IDLE_ID

    def add(self, chunk: np.ndarray) -> None:
        chunk = np.asarray(chunk, np.float32)
        self.tokens = chunk if len(self.tokens) == 0 else np.concatenate([self.tokens, chunk])

    def index(self, elapsed: float, token_hz: float) -> int:
        return token_index(elapsed, token_hz)

    def token(self, elapsed: float, token_hz: float) -> np.ndarray:
        n = len(self.tokens)
        if not self.loop and token_index(elapsed, token_hz) >= n and not self.done:
            self.underruns += 1
        return self.tokens[token_slot(elapsed, token_hz, n, self.loop)]

    def length_s(self, token_hz: float) -> float:
        return len(self.tokens) / token_hz

    def finished(self, elapsed: float, token_hz: float) -> bool:
        return self.done and not self.loop and elapsed >= self.length_s(token_hz)


class Events(Protocol):
    """Where the controller reports what happened (the server publishes these on LCM)."""

    def transition(self, old: Mode, new: Mode, reason: str) -> None: ...

    def prompt(self, kind: str, motion: Motion, reason: str, now: float) -> None: ...


@dataclass
class TickTiming:
    read: float = 0.0
    obs: float = 0.0
    infer: float = 0.0
    publish: float = 0.0


class Controller:
    """One control step per ``tick``; thread-unsafe by design (the loop thread owns it)."""

    def __init__(
        self,
        student: Student,
        spec: ControlSpec,
        cfg: ServeConfig,
        robot: Robot,
        events: Events,
        facts: G1Facts = G1,
        link_fault: Callable[[float], str | None] | None = None,
    ):
        self.student, self.spec, self.cfg, self.robot = student, spec, cfg, robot
        self.events, self.facts, self.link_fault = events, facts, link_fault
        self.monitor = StateMonitor(cfg.safety, cfg.period, facts)
        self.limits = CommandLimits.from_facts(facts)
        self.history = History()
        self.rng = np.random.default_rng(cfg.seed)
        self.zero_noise = np.zeros(ACTION_DIM, np.float32)
        self.mode = Mode.WAIT_STATE
        self.fault_reason = ""
        self.last_transition = ""
        self.transitions = 0
        self.seq = 0
        self.idle = Motion(prompt=None, loop=True)
        self.motion: Motion | None = None
        self.pending: dict[str, Motion] = {}
        self.timing = TickTiming()
        self.last_state: LowState | None = None
        self.now = 0.0
        self._reset_motion_state()

    def _reset_motion_state(self) -> None:
        self.last_action = np.zeros(ACTION_DIM, np.float32)
        self.last_q_des: np.ndarray | None = None
        self.yaw_ref = 0.0
        self.commanding_ticks = 0
        self._restart_student()

    def _restart_student(self) -> None:
        """The student starts from rest: an empty history, and no chunks to ensemble."""
        self.history.reset()
        reset = getattr(self.student, "reset", None)
        if reset is not None:
            reset()

    # ------------------------------------------------------------------ transitions
    def _go(self, new: Mode, reason: str) -> None:
        old, self.mode = self.mode, new
        self.transitions += 1
        self.last_transition = f"{old.name}->{new.name}: {reason}"
        self.events.transition(old, new, reason)

    def fault(self, reason: str, st: LowState | None, now: float) -> None:
        """Damping now, latched until ``reset``; the running motion and every prompt still
        waiting are preempted (none starts after the reset)."""
        if self.mode != Mode.DAMP:
            self.fault_reason = reason
            self._end_motion("preempted", f"fault: {reason}", now)
            for m in list(self.pending.values()):  # never start them after a reset
                self.pending.pop(m.id)
                self.events.prompt("preempted", m, f"fault: {reason}", now)
            self._go(Mode.DAMP, reason)
        self._send_damping(st)

    def estop(self, source: str, now: float) -> None:
        self.fault(f"e-stop ({source})" if source else "e-stop", self.last_state, now)

    def reset(self, now: float) -> bool:
        """Leave DAMP through the stand-up ramp (or wait for state if there is none)."""
        if self.mode != Mode.DAMP:
            return False
        self.fault_reason = ""
        self.monitor.reset()
        self._reset_motion_state()
        self._go(Mode.WAIT_STATE, "reset")
        return True

    def stop_motion(self, now: float) -> bool:
        """End the current motion and return to idle."""
        if self.mode != Mode.EXECUTE:
            return False
        self._end_motion("finished", "stopped by operator", now)
        self._enter_idle(now, "motion stopped")
        return True

    def _end_motion(self, kind: str, reason: str, now: float) -> None:
        if self.motion is not None:
            self.events.prompt(kind, self.motion, reason, now)
            self.pending.pop(self.motion.id, None)
            self.motion = None

    # ------------------------------------------------------------------ latents
    def on_tokens(
        self,
        prompt: Prompt | None,
        chunk: np.ndarray,
        done: bool,
        now: float,
        first_token_ms: float = -1.0,
        full_latent_ms: float = -1.0,
        stages: dict | None = None,
    ) -> None:
        """Generated tokens for the idle latent (``prompt=None``) or a prompt."""
        if prompt is None:
            m = self.idle
        else:
            m = self.pending.setdefault(prompt.id, Motion(prompt=prompt))
        if stages:
            m.stages = dict(stages)
            if not m.stages_first and len(chunk):
                m.stages_first = dict(stages)
        if len(chunk):
            m.add(chunk)
        if first_token_ms >= 0 and m.first_token_ms < 0:
            m.first_token_ms = first_token_ms
        if done:
            m.done = True
            m.full_latent_ms = full_latent_ms
        if prompt is not None and m.start is None:
            self._maybe_start(m, now)

    def abandon(self, prompt: Prompt, reason: str, now: float) -> None:
        """The generator dropped a prompt before it started (superseded or failed)."""
        m = self.pending.get(prompt.id) or Motion(prompt=prompt)
        if m is self.motion:
            m.done = True  # run to the end of the tokens that exist
            return
        self.pending.pop(prompt.id, None)
        self.events.prompt("preempted", m, reason, now)

    def _maybe_start(self, m: Motion, now: float) -> None:
        if len(m.tokens) == 0 or self.mode not in (Mode.IDLE, Mode.EXECUTE):
            return
        newest = max(self.pending.values(), key=lambda x: x.prompt.rx_time)
        if m is not newest:
            return
        if self.motion is not None:
            old = self.motion
            if old.finished(now - old.start, self.spec.token_hz):  # in its settle phase
                self._end_motion("finished", f"settle phase cut by prompt {m.id}", now)
            else:
                self._end_motion("preempted", f"preempted by prompt {m.id}", now)
        for other in [p for p in self.pending.values() if p is not m and p.start is None]:
            self.events.prompt("preempted", other, f"superseded by prompt {m.id}", now)
            self.pending.pop(other.id)
        m.start = now
        self.motion = m
        if self.last_state is not None:
            self.yaw_ref = heading(self.last_state.imu_quat)
        if self.mode != Mode.EXECUTE:
            self._go(Mode.EXECUTE, f"prompt {m.id} started")
        self.events.prompt("started", m, "", now)

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> None:
        prev, self.now = self.now, now
        t0 = time.perf_counter()
        st = self.robot.read_state()
        self.timing.read = time.perf_counter() - t0
        if st is not None:
            self.last_state = st
        if self.mode == Mode.DAMP:
            self._send_damping(st)
            return
        # Our own stall is named first: after a frozen loop the state is stale
        # too, but only because we were not there to read it.
        stalled = self._watchdog(prev, now)
        stale = self.monitor.stale(st, now)
        if stalled or stale:
            if self.mode != Mode.WAIT_STATE:
                self.fault(stalled or stale, st, now)
            return
        reason = self.monitor.check(st) or self._link_fault(now) or self._motor_fault(st)
        if reason:
            self.fault(reason, st, now)
            return
        if self.mode == Mode.WAIT_STATE:
            if not self.idle.done:
                return  # IDLE promises a generator ready for prompts: its first job is done
            self._enter_stand(st, now)
        if self.mode == Mode.STAND or (self.mode == Mode.IDLE and not self._idle_policy):
            self._stand(st, now)
        else:
            self._policy(st, now)

    def _watchdog(self, prev: float, now: float) -> str | None:
        gap = now - prev
        limit = self.cfg.safety.watchdog_ticks * self.cfg.period
        if self.mode != Mode.WAIT_STATE and prev > 0 and gap > limit:
            return f"watchdog: control loop stalled {gap * 1e3:.0f} ms"
        return None

    def _link_fault(self, now: float) -> str | None:
        return self.link_fault(now) if self.link_fault else None

    def _motor_fault(self, st: LowState) -> str | None:
        grace = self.cfg.safety.motor_mode_grace_ticks
        if self.commanding_ticks > grace and st.motor_mode == MotorMode.DAMPING:
            return "robot motors in damping (our commands are not arriving)"
        return None

    # ------------------------------------------------------------------ STAND
    @property
    def _idle_policy(self) -> bool:
        return self.cfg.idle_control == "policy"

    def _start_ramp(self, q: np.ndarray, now: float) -> str:
        """Ramp from ``q`` to home (smoothstep, at most ``stand_ramp_speed``); says how long."""
        self.stand_q0 = q.copy()
        err = float(np.max(np.abs(q - self.spec.home_q)))
        self.stand_T = max(self.cfg.stand_min_s, err / self.cfg.stand_ramp_speed)
        self.stand_t0 = now
        return f"ramp to home over {self.stand_T:.1f} s (max error {err:.2f} rad)"

    def _enter_stand(self, st: LowState, now: float) -> None:
        self._go(Mode.STAND, self._start_ramp(st.q, now))

    def _stand(self, st: LowState, now: float) -> None:
        s = min(1.0, (now - self.stand_t0) / self.stand_T)
        w = s * s * (3.0 - 2.0 * s)  # smoothstep: zero velocity at both ends
        q_des = self.stand_q0 + (self.spec.home_q - self.stand_q0) * w
        self.timing.obs = self.timing.infer = 0.0  # no student in this tick
        self._send(st, q_des, self.facts.stand_kp, self.facts.stand_kd)
        if self.mode != Mode.STAND:
            return
        done = now - self.stand_t0 >= self.stand_T + self.cfg.stand_settle_s
        if done and self.idle.done and len(self.idle.tokens):
            self._enter_idle(now, "standing")

    def _enter_idle(self, now: float, reason: str) -> None:
        if not self._idle_policy and self.mode == Mode.EXECUTE and self.last_state is not None:
            reason += f"; {self._start_ramp(self.last_state.q, now)} at the stand gains"
        self.idle.start = now
        self.motion = None
        if not (self._idle_policy and self.mode == Mode.EXECUTE):
            # the student (re)starts from rest; one that keeps running keeps its inputs
            # continuous, as it never saw a jump in its history or last action in training
            self._restart_student()
            self.last_action = np.zeros(ACTION_DIM, np.float32)
            if self.last_state is not None:
                self.yaw_ref = heading(self.last_state.imu_quat)
        self._go(Mode.IDLE, reason)
        newest = [m for m in self.pending.values() if len(m.tokens) and m.start is None]
        if newest:
            self._maybe_start(max(newest, key=lambda x: x.prompt.rx_time), now)

    # ------------------------------------------------------------------ IDLE / EXECUTE
    def _policy(self, st: LowState, now: float) -> None:
        t0 = time.perf_counter()
        m = self.motion if self.mode == Mode.EXECUTE else self.idle
        if self.mode == Mode.EXECUTE and m.finished(now - m.start, self.spec.token_hz):
            settled = self._settled(m, st, now)
            if settled is None:  # the student keeps balancing
                self._run_student(st, self.idle if self.cfg.settle_latent == "idle" else m, now, t0)
                return
            self._end_motion("finished", "", now)
            self._enter_idle(now, f"motion finished; {settled}")
            if not self._idle_policy:
                self._stand(st, now)
                return
            m = self.idle
        self._run_student(st, m, now, t0)

    def _settled(self, m: Motion, st: LowState, now: float) -> str | None:
        """Past the motion's last token: None while the student should keep balancing, else
        why the settle phase ends (still for ``settle_still_s``, or ``settle_max_s``)."""
        c = self.cfg
        over = now - m.start - m.length_s(self.spec.token_hz)
        if over >= c.settle_max_s:
            if c.settle_max_s == 0.0:
                return "no settle phase"
            return f"settle phase cut at {c.settle_max_s:.1f} s (still moving)"
        if float(np.linalg.norm(st.imu_gyro)) >= c.settle_gyro_rad_s:
            m.still_since = None
            return None
        if m.still_since is None:
            m.still_since = now
        if now - m.still_since >= c.settle_still_s:
            return f"still after {over:.1f} s"
        return None

    def _run_student(self, st: LowState, m: Motion, now: float, t0: float) -> None:
        latent = m.token(now - m.start, self.spec.token_hz)
        obs = proprio(
            st.q, st.dq, self.last_action, st.imu_gyro, st.imu_quat, self.yaw_ref, self.spec.home_q
        )
        hist = self.history.push(obs)
        noise = (
            self.rng.standard_normal(ACTION_DIM).astype(np.float32)
            if self.cfg.noise == "gaussian"
            else self.zero_noise
        )
        t1 = time.perf_counter()
        action = self.student.act(hist, latent, noise)
        t2 = time.perf_counter()
        self.timing.obs, self.timing.infer = t1 - t0, t2 - t1
        if hist.shape != (HISTORY_DIM,) or not np.isfinite(action).all():
            self.fault("nonfinite action from the student", st, now)
            return
        self.last_action = np.asarray(action, np.float32)
        q_des = self.spec.home_q + self.spec.action_scale * self.last_action
        self._send(st, q_des, self.spec.kp, self.spec.kd)

    # ------------------------------------------------------------------ commands
    def _send(self, st: LowState, q_des: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        t0 = time.perf_counter()
        q = shape_q_des(q_des, self.last_q_des, self.cfg.safety.max_dq_des_per_tick, self.facts)
        self.seq += 1
        cmd = LowCmd(
            q=q,
            kp=np.asarray(kp),
            kd=np.asarray(kd),
            seq=self.seq,
            state_seq=st.seq,
            utime=time.time_ns() // 1000,
        )
        why = check_command(cmd, self.limits)
        if why != Reject.NONE:
            self.fault(f"refusing to send an invalid command ({why.text})", st, self.now)
            return
        self.robot.send(cmd)
        self.last_q_des = q
        self.commanding_ticks += 1
        self.timing.publish = time.perf_counter() - t0

    def _send_damping(self, st: LowState | None) -> None:
        self.seq += 1
        cmd = LowCmd.damping(
            self.facts, seq=self.seq, state_seq=st.seq if st else -1, utime=time.time_ns() // 1000
        )
        self.robot.send(cmd)
        self.commanding_ticks = 0

    def damping_burst(self, n: int, wait: Callable[[], None]) -> None:
        """Send ``n`` damping commands, one per control period (every exit path)."""
        for _ in range(n):
            self._send_damping(self.last_state)
            wait()
