"""A lossy LCM relay between the robot and the controller, for fault injection.

The robot (``rgd sim``) and the controller (``rgd serve``) use two LCM URLs; the relay
forwards state robot -> controller and commands controller -> robot, dropping each message
with a probability, optionally stalling all traffic for a while, and shifting the sender's
clock (``utime``) to emulate a clock jump. ``rgd netem`` runs it.
"""

from __future__ import annotations

import select
import time

import numpy as np
from pydantic import Field

import lcm_types as T
from rgd import protocol
from rgd.config import RgdConfig


class NetemConfig(RgdConfig):
    robot_url: str = Field(description="LCM URL the robot (rgd sim) uses.")
    controller_url: str = Field(description="LCM URL the controller (rgd serve) uses.")
    drop_state: float = Field(0.0, ge=0.0, le=1.0, description="Lowstate loss probability.")
    drop_cmd: float = Field(0.0, ge=0.0, le=1.0, description="Lowcmd loss probability.")
    stall_at_s: float | None = Field(None, ge=0.0, description="Hold all traffic from here [s].")
    stall_s: float = Field(0.0, ge=0.0, le=60.0, description="Length of the stall [s].")
    clock_jump_at_s: float | None = Field(None, ge=0.0, description="Shift robot utime from [s].")
    clock_jump_s: float = Field(0.0, description="Shift applied to lowstate utime [s].")
    duration_s: float | None = Field(None, gt=0.0, description="Stop after [s].")
    armed: bool = Field(
        True,
        description="Impair from the start; if false, relay cleanly until armed (SIGUSR1), so "
        "a test can let the system come up first. Times are counted from arming.",
    )
    seed: int = Field(0, ge=0, description="Seed for the loss draws.")


class Netem:
    def __init__(self, cfg: NetemConfig):
        self.cfg = cfg
        self.robot = protocol.open_lcm(cfg.robot_url)
        self.ctrl = protocol.open_lcm(cfg.controller_url)
        self.rng = np.random.default_rng(cfg.seed)
        self.t0 = time.monotonic()
        self.armed_at: float | None = self.t0 if cfg.armed else None
        self.counts = {"state_in": 0, "state_out": 0, "cmd_in": 0, "cmd_out": 0}
        self.stop = False
        self.robot.subscribe(protocol.LOWSTATE, self._state)
        self.robot.subscribe(protocol.SIM_TRUTH, self._truth)
        self.ctrl.subscribe(protocol.LOWCMD, self._cmd)

    def arm(self) -> None:
        if self.armed_at is None:
            self.armed_at = time.monotonic()

    def _elapsed(self) -> float:
        """Seconds since arming (-1 while not armed)."""
        return -1.0 if self.armed_at is None else time.monotonic() - self.armed_at

    def _stalled(self) -> bool:
        c, t = self.cfg, self._elapsed()
        return c.stall_at_s is not None and c.stall_at_s <= t < c.stall_at_s + c.stall_s

    def _lost(self, p: float) -> bool:
        return self.armed_at is not None and p > 0 and self.rng.random() < p

    def _state(self, ch: str, data: bytes) -> None:
        self.counts["state_in"] += 1
        if self._stalled() or self._lost(self.cfg.drop_state):
            return
        c = self.cfg
        if c.clock_jump_at_s is not None and self._elapsed() >= c.clock_jump_at_s:
            msg = T.lowstate_t.decode(data)
            msg.utime += int(c.clock_jump_s * 1e6)
            data = msg.encode()
        self.counts["state_out"] += 1
        self.ctrl.publish(ch, data)

    def _truth(self, ch: str, data: bytes) -> None:
        if not self._stalled():
            self.ctrl.publish(ch, data)

    def _cmd(self, ch: str, data: bytes) -> None:
        self.counts["cmd_in"] += 1
        if self._stalled() or self._lost(self.cfg.drop_cmd):
            return
        self.counts["cmd_out"] += 1
        self.robot.publish(ch, data)

    def run(self) -> dict:
        fds = {self.robot.fileno(): self.robot, self.ctrl.fileno(): self.ctrl}
        while not self.stop:
            if self.cfg.duration_s and time.monotonic() - self.t0 > self.cfg.duration_s:
                break
            ready, _, _ = select.select(list(fds), [], [], 0.05)
            for fd in ready:
                fds[fd].handle()
        return dict(self.counts)
