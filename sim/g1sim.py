"""``G1Sim``: the one simulator core behind ``rgd sim``, the training environments and evaluation.

It emulates the G1's low-level controller the way a real G1 behaves from the controller's
side: commands are validated on receipt, then take effect after a per-command latency (drawn
from a window, seeded), may be lost, and fall back to damping when none arrive for the motor
timeout. The PD law and effort clip run inside MuJoCo actuators at every physics step.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from rgd.robot import (
    CmdMode,
    CommandLimits,
    LowCmd,
    LowState,
    MotorMode,
    Reject,
    SimTruth,
    check_command,
)
from sim.config import G1SimConfig
from sim.g1_facts import G1, G1Facts
from sim.g1_model import (
    ModelOptions,
    build_g1_model,
    index_model,
    load_robot_xml,
    lowest_point,
    set_pose,
)


@dataclass
class LinkStats:
    """What happened to the commands that reached the robot."""

    received: int = 0
    rejected: int = 0
    dropped: int = 0
    undecodable: int = 0
    applied: int = 0
    last_reject: Reject = Reject.NONE

    def __post_init__(self) -> None:
        self.by_reason: dict[str, int] = {}

    def reject(self, why: Reject) -> None:
        self.rejected += 1
        self.last_reject = why
        self.by_reason[why.name.lower()] = self.by_reason.get(why.name.lower(), 0) + 1


@dataclass
class Applied:
    """The command in force and when it took effect (sim time) and arrived (sim time)."""

    seq: int
    state_seq: int
    utime: int
    applied_at: float
    received_at: float


class G1Sim:
    """A simulated G1 with its low-level controller. Implements ``rgd.robot.Robot``."""

    def __init__(self, cfg: G1SimConfig | None = None, facts: G1Facts = G1):
        self.cfg = cfg or G1SimConfig()
        self.facts = facts
        opts = ModelOptions(timestep=self.cfg.physics_dt, floor_friction=self.cfg.floor_friction)
        if self.cfg.robot_xml:
            self.model = load_robot_xml(self.cfg.robot_xml, facts, opts)
        else:
            self.model = build_g1_model(facts, opts)
        self.data = mujoco.MjData(self.model)
        self.idx = index_model(self.model, facts)
        self.limits = CommandLimits.from_facts(facts, self.cfg.gain_bound_scale)
        self._base_friction = self.model.geom_friction[:, 0].copy()
        self.rng = np.random.default_rng(self.cfg.seed)
        self.kp_scale = np.ones(facts.num_joints)
        self.reset()

    # ------------------------------------------------------------------ reset / pose
    def reset(
        self,
        q: np.ndarray | None = None,
        root_pos: np.ndarray | None = None,
        root_quat: np.ndarray | None = None,
        dq: np.ndarray | None = None,
        root_lin_vel: np.ndarray | None = None,
        root_ang_vel: np.ndarray | None = None,
        ground_align: bool = False,
    ) -> None:
        """Put the robot in a pose (default: home) and reset the low level's link state.

        This is the reference-state-initialization hook: training passes a reference frame's
        root pose, joint positions and velocities. ``ground_align`` lifts the robot so no
        geom starts below the floor.
        """
        set_pose(
            self.model,
            self.data,
            self.idx,
            self.facts,
            q,
            root_pos,
            root_quat,
            dq,
            root_lin_vel,
            root_ang_vel,
            ground_align,
        )
        self._gantry_anchor = self.data.qpos[0:3].copy()
        self.tick = 0
        self.link = LinkStats()
        self._queue: list[tuple[float, int, float, LowCmd]] = []
        self._owner: int | None = None
        self._last_seq = -1
        self._last_rx = -np.inf
        self._accepted = 0
        self._applied_order = 0
        self.applied: Applied | None = None
        self._pushes: list[tuple[float, np.ndarray]] = []
        if self.cfg.start == "damped":
            self._set_damping()
        else:
            self._set_hold()
        mujoco.mj_forward(self.model, self.data)

    def lowest_point(self) -> float:
        """Height of the lowest point of any robot geom (m); negative means penetration."""
        return lowest_point(self.model, self.data, self.idx.floor_geom_id)

    # ------------------------------------------------------------------ motor modes
    def _write_pd(self, q, dq, kp, kd, tau_ff) -> None:
        a = self.idx.actuator_ids
        kp_eff = kp * self.kp_scale
        self.model.actuator_biasprm[a, 1] = -kp_eff
        self.model.actuator_biasprm[a, 2] = -kd
        self.data.ctrl[a] = kp_eff * q + kd * dq + tau_ff
        self._pd = (q, dq, kp, kd, tau_ff)

    def _set_hold(self) -> None:
        f = self.facts
        z = np.zeros(f.num_joints)
        self._write_pd(f.home_q.copy(), z, f.stand_kp.copy(), f.stand_kd.copy(), z)
        self.motor_mode = MotorMode.HOLD

    def _set_damping(self, kd: np.ndarray | None = None) -> None:
        z = np.zeros(self.facts.num_joints)
        self._write_pd(z, z, z, self.facts.kd.copy() if kd is None else kd, z)
        self.motor_mode = MotorMode.DAMPING

    def _apply(self, cmd: LowCmd) -> None:
        if cmd.mode == CmdMode.DAMPING:
            self._set_damping(cmd.kd.copy())
        else:
            self._write_pd(cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau_ff)
            self.motor_mode = MotorMode.NORMAL

    # ------------------------------------------------------------------ commands
    @property
    def time(self) -> float:
        return float(self.data.time)

    def draw_latency(self) -> float:
        lo, hi = self.cfg.latency_ms
        return (lo if hi <= lo else float(self.rng.uniform(lo, hi))) * 1e-3

    def submit(self, cmd: LowCmd, rx_time: float | None = None) -> Reject:
        """A command arrives at sim time ``rx_time`` (default now). Lost, refused, or queued
        to take effect after its latency. Returns why it was refused (``Reject.NONE`` if not)."""
        rx = self.time if rx_time is None else rx_time
        if self.cfg.drop_prob > 0 and self.rng.random() < self.cfg.drop_prob:
            self.link.dropped += 1
            return Reject.NONE
        self.link.received += 1
        why = check_command(cmd, self.limits)
        if why == Reject.NONE:
            why = self._check_link(cmd, rx)
        if why != Reject.NONE:
            self.link.reject(why)
            return why
        self._owner = cmd.source_id
        self._last_seq = cmd.seq
        self._last_rx = rx
        due = rx + self.draw_latency()
        self._accepted += 1  # arrival order: a later arrival overtakes an earlier one
        heapq.heappush(self._queue, (due, self._accepted, rx, cmd))
        return Reject.NONE

    def _check_link(self, cmd: LowCmd, rx: float) -> Reject:
        """One controller at a time, strictly increasing seq; a new controller may take over
        only once the previous one has gone quiet for the motor timeout."""
        quiet = rx - self._last_rx > self.cfg.motor_timeout_s
        if self._owner is not None and cmd.source_id != self._owner:
            if not quiet:
                return Reject.OTHER_SOURCE
            self._last_seq = -1
        if cmd.seq <= self._last_seq and not quiet:
            return Reject.STALE_SEQ
        return Reject.NONE

    def note_undecodable(self) -> None:
        self.link.undecodable += 1
        self.link.last_reject = Reject.UNDECODABLE

    def send(self, cmd: LowCmd) -> None:
        """``Robot`` interface: the command arrives now."""
        self.submit(cmd)

    # ------------------------------------------------------------------ stepping
    def _apply_due(self) -> None:
        """Apply the newest command whose delay has elapsed (rounded to the nearest tick);
        older ones overtaken by it are discarded, as a late packet would be."""
        horizon = self.time + 0.5 * self.cfg.tick_dt
        newest = None
        while self._queue and self._queue[0][0] <= horizon:
            item = heapq.heappop(self._queue)
            if item[1] > self._applied_order and (newest is None or item[1] > newest[1]):
                newest = item
        if newest is not None:
            _, order, rx, cmd = newest
            self._apply(cmd)
            self._applied_order = order
            self.link.applied += 1
            self.applied = Applied(cmd.seq, cmd.state_seq, cmd.utime, self.time, rx)

    def _check_timeout(self) -> None:
        if (
            self.motor_mode == MotorMode.NORMAL
            and self.time - self._last_rx > self.cfg.motor_timeout_s
        ):
            self._set_damping()

    def step(self) -> None:
        """One low-level tick: due commands, motor timeout, pushes, physics substeps."""
        self._apply_due()
        self._check_timeout()
        if self._pushes and self._pushes[0][0] <= self.time:
            _, dv = self._pushes.pop(0)
            self.data.qvel[0 : len(dv)] += dv
        for _ in range(self.cfg.substeps):
            if self.cfg.gantry:
                self._gantry_wrench()
            mujoco.mj_step(self.model, self.data)
        self.tick += 1

    # gantry: a stiff spring-damper between the pelvis and its pose when the gantry was set
    GANTRY_K = (6000.0, 800.0)  # N/m, N*s/m
    GANTRY_KR = (600.0, 60.0)  # N*m/rad, N*m*s/rad

    def _gantry_wrench(self) -> None:
        d, b = self.data, self.idx.root_body_id
        k, c = self.GANTRY_K
        kr, cr = self.GANTRY_KR
        force = k * (self._gantry_anchor - d.qpos[0:3]) - c * d.qvel[0:3]
        w, x, y, z = d.qpos[3:7]
        up = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        axis = np.cross(up, [0.0, 0.0, 1.0])  # rotate body-up back to world-up (roll/pitch)
        ang_vel_world = d.xmat[b].reshape(3, 3) @ d.qvel[3:6]
        torque = kr * axis - cr * np.array([ang_vel_world[0], ang_vel_world[1], 0.0])
        d.xfrc_applied[b, 0:3] = force
        d.xfrc_applied[b, 3:6] = torque

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds * self.cfg.lowlevel_hz)):
            self.step()

    # ------------------------------------------------------------------ randomization hooks
    def set_friction(self, mu: float) -> None:
        """Sliding friction of every geom (MuJoCo takes the max of a pair, so all change)."""
        self.model.geom_friction[:, 0] = mu

    def reset_friction(self) -> None:
        self.model.geom_friction[:, 0] = self._base_friction

    def set_kp_scale(self, scale: float | np.ndarray) -> None:
        """Motor gain error: the applied kp is the commanded kp times ``scale``."""
        self.kp_scale = np.broadcast_to(np.asarray(scale, dtype=np.float64), self.kp_scale.shape)
        self._write_pd(*self._pd)

    def push(self, dv: np.ndarray, at_time: float | None = None) -> None:
        """Add a root velocity change ``dv`` (m/s, world xy or xyz) now or at ``at_time``."""
        t = self.time if at_time is None else at_time
        self._pushes.append((t, np.asarray(dv, dtype=np.float64)))
        self._pushes.sort(key=lambda p: p[0])

    # ------------------------------------------------------------------ reading
    def read_state(self) -> LowState:
        """``Robot`` interface: the current low-level state."""
        d, ix = self.data, self.idx
        s = d.sensordata
        applied = self.applied
        return LowState(
            q=d.qpos[ix.qpos_adr].copy(),
            dq=d.qvel[ix.dof_adr].copy(),
            tau_est=d.actuator_force[ix.actuator_ids].copy(),
            imu_quat=s[ix.sensor_quat : ix.sensor_quat + 4].copy(),
            imu_gyro=s[ix.sensor_gyro : ix.sensor_gyro + 3].copy(),
            imu_accel=s[ix.sensor_acc : ix.sensor_acc + 3].copy(),
            foot_force=self.foot_forces(),
            motor_mode=int(self.motor_mode),
            seq=self.tick,
            tick=self.tick,
            utime=int(self.time * 1e6),
            cmd_received=self.link.received,
            cmd_rejected=self.link.rejected,
            cmd_dropped=self.link.dropped,
            cmd_undecodable=self.link.undecodable,
            last_reject=int(self.link.last_reject),
            cmd_applied_seq=applied.seq if applied else -1,
            cmd_applied_utime=int(applied.applied_at * 1e6) if applied else 0,
            rx_time=self.time,
        )

    def foot_forces(self) -> np.ndarray:
        """Ground reaction force magnitude on each foot (N), from MuJoCo's contact wrench."""
        f = self.data.cfrc_ext[self.idx.foot_body_ids, 3:6]
        return np.sqrt((f * f).sum(axis=1))

    def truth(self) -> SimTruth:
        """Privileged state for evaluation (never sent to the controller)."""
        d = self.data
        return SimTruth(
            root_pos=d.qpos[0:3].copy(),
            root_quat=d.qpos[3:7].copy(),
            root_lin_vel=d.qvel[0:3].copy(),
            root_ang_vel=d.qvel[3:6].copy(),
            keybody_pos=d.xpos[self.idx.keybody_ids].copy(),
            foot_contact=self.foot_forces() > self.cfg.contact_force_threshold,
            sim_time=self.time,
            seq=self.tick,
            tick=self.tick,
            utime=int(self.time * 1e6),
        )

    def pelvis_height(self) -> float:
        return float(self.data.qpos[2])

    def tilt(self) -> float:
        """Angle between the pelvis z axis and world up (rad)."""
        w, x, y, z = self.data.qpos[3:7]
        up_z = 1.0 - 2.0 * (x * x + y * y)
        return math.acos(max(-1.0, min(1.0, up_z)))
