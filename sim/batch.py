"""``G1SimBatch``: N G1 low levels stepped in parallel, with ``G1Sim``'s exact semantics.

Training and evaluation need many robots at once, and they must be the robot of ``rgd sim``:
the same model builder, the same PD-inside-actuator law (``ctrl = kp*q_des + kd*dq_des +
tau_ff`` with ``biasprm = (-kp*kp_scale, -kd)``, effort-clipped), the same command latency queue
(a command takes effect at the first tick whose time is within half a tick of its due time;
a later arrival overtakes an older one), the same motor timeout, the same pushes and the same
start mode. Each environment owns its ``MjModel`` (friction and P-gain randomization change
model parameters) and its ``MjData``; a thread pool steps them, and ``mj_step`` releases the
GIL, so two threads use two cores.

Why not ``mujoco.rollout``: it takes ``qacc_warmstart`` only as an input and returns no
warmstart, so restarting it every 20 ms control step loses the solver's warm start; measured
here that alone moves a 2 s standing trajectory by 2.5e-8 against ``G1Sim``, more than the
1e-9 parity this module promises. Persistent ``MjData`` keep it, so N = 1 is bit-identical to
``G1Sim``. ``bench/env_throughput.py`` measures both against each other.
"""

from __future__ import annotations

import copy
import heapq
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import mujoco
import numpy as np

from rgd.robot import MotorMode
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
from sim.guide import RootGuide

_NORMAL, _DAMPING, _HOLD = int(MotorMode.NORMAL), int(MotorMode.DAMPING), int(MotorMode.HOLD)
_ZERO = np.zeros(G1.num_joints)
_ZERO.setflags(write=False)


@dataclass
class PDCommand:
    """One joint-level command as the low level applies it (arrays of 23, facts order)."""

    q: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    dq: np.ndarray = field(default_factory=lambda: _ZERO)
    tau_ff: np.ndarray = field(default_factory=lambda: _ZERO)
    damping: bool = False


@dataclass
class _Link:
    """Per-environment low-level link state: the latency queue and the command in force."""

    queue: list = field(default_factory=list)  # (due, order, rx, PDCommand)
    accepted: int = 0
    applied_order: int = 0
    last_rx: float = -np.inf
    applied: int = 0
    pushes: list = field(default_factory=list)  # (time, dv)


class G1SimBatch:
    """``num_envs`` simulated G1s with their low-level controllers, stepped in parallel."""

    def __init__(
        self,
        num_envs: int,
        cfg: G1SimConfig | None = None,
        facts: G1Facts = G1,
        nthread: int = 2,
        seed: int | None = None,
    ):
        self.cfg = cfg or G1SimConfig()
        if self.cfg.gantry:
            raise ValueError("G1SimBatch does not emulate the gantry (rgd sim --gantry only)")
        self.facts, self.num_envs = facts, num_envs
        base = self._build_model()
        self.models = [copy.deepcopy(base) for _ in range(num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.idx = index_model(base, facts)
        self._act = self.idx.actuator_ids
        self._base_friction = base.geom_friction[:, 0].copy()
        s0 = self.cfg.seed if seed is None else seed
        # env i draws latencies like a G1Sim seeded with seed + i
        self.rngs = [np.random.default_rng(s0 + i) for i in range(num_envs)]
        self.kp_scale = np.ones((num_envs, facts.num_joints))
        self.motor_mode: list[int] = [_HOLD] * num_envs
        self._pd: list[PDCommand] = [None] * num_envs  # type: ignore[list-item]
        self.links = [_Link() for _ in range(num_envs)]
        self.guides: list[RootGuide | None] = [None] * num_envs
        self.ticks = np.zeros(num_envs, dtype=np.int64)
        self.nthread = max(1, min(nthread, num_envs))
        self._pool = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
        self._chunks = [list(range(k, num_envs, self.nthread)) for k in range(self.nthread)]
        for i in range(num_envs):
            self.reset(i)

    def _build_model(self) -> mujoco.MjModel:
        opts = ModelOptions(timestep=self.cfg.physics_dt, floor_friction=self.cfg.floor_friction)
        if self.cfg.robot_xml:
            return load_robot_xml(self.cfg.robot_xml, self.facts, opts)
        return build_g1_model(self.facts, opts)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ------------------------------------------------------------------ reset / pose
    def reset(
        self,
        i: int,
        q: np.ndarray | None = None,
        root_pos: np.ndarray | None = None,
        root_quat: np.ndarray | None = None,
        dq: np.ndarray | None = None,
        root_lin_vel: np.ndarray | None = None,
        root_ang_vel: np.ndarray | None = None,
        ground_align: bool = False,
        hold: PDCommand | None = None,
    ) -> None:
        """``G1Sim.reset`` for env ``i``. ``hold`` is the hook G1Sim lacks: a command already
        in force at reset (as if the controller had been running), instead of the sim's start
        mode (stand gains at home, or damped), so reference-state initialization does not
        start with a 10x-stiff pull towards the home pose."""
        d = self.datas[i]
        set_pose(
            self.models[i],
            d,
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
        self.ticks[i] = 0
        self.links[i] = _Link()
        self.guides[i] = None
        d.xfrc_applied[:] = 0.0
        if hold is not None:
            self._write_pd(i, hold)
            self.motor_mode[i] = _DAMPING if hold.damping else _NORMAL
            self.links[i].last_rx = d.time  # the running controller was just heard from
        elif self.cfg.start == "damped":
            self._set_damping(i)
        else:
            f = self.facts
            self._write_pd(i, PDCommand(f.home_q.copy(), f.stand_kp.copy(), f.stand_kd.copy()))
            self.motor_mode[i] = _HOLD
        mujoco.mj_forward(self.models[i], d)

    def lowest_point(self, i: int) -> float:
        """Height of the lowest point of any robot geom of env ``i`` (m), as ``G1Sim``."""
        return lowest_point(self.models[i], self.datas[i], self.idx.floor_geom_id)

    # ------------------------------------------------------------------ motor modes
    def _write_pd(self, i: int, c: PDCommand) -> None:
        """Exactly ``G1Sim._write_pd``: gains into the actuator bias, targets into ctrl."""
        m, d, a = self.models[i], self.datas[i], self._act
        kp_eff = c.kp * self.kp_scale[i]
        m.actuator_biasprm[a, 1] = -kp_eff
        m.actuator_biasprm[a, 2] = -c.kd
        d.ctrl[a] = kp_eff * c.q + c.kd * c.dq + c.tau_ff
        self._pd[i] = c

    def _set_damping(self, i: int, kd: np.ndarray | None = None) -> None:
        z = np.zeros(self.facts.num_joints)
        kd = self.facts.kd.copy() if kd is None else kd
        self._write_pd(i, PDCommand(z, z.copy(), kd, damping=True))
        self.motor_mode[i] = _DAMPING

    # ------------------------------------------------------------------ commands
    def draw_latency(self, i: int) -> float:
        lo, hi = self.cfg.latency_ms
        return (lo if hi <= lo else float(self.rngs[i].uniform(lo, hi))) * 1e-3

    def submit(self, i: int, cmd: PDCommand, latency_s: float | None = None) -> None:
        """A command from the (single, trusted) controller arrives at env ``i`` now and is
        queued to take effect after ``latency_s`` (default: drawn like ``G1Sim``)."""
        link, rx = self.links[i], float(self.datas[i].time)
        link.last_rx = rx
        due = rx + (self.draw_latency(i) if latency_s is None else latency_s)
        link.accepted += 1
        heapq.heappush(link.queue, (due, link.accepted, rx, cmd))

    def submit_positions(self, q_des: np.ndarray, latency_s: np.ndarray | None = None) -> None:
        """Position targets (N, 23) with the facts' (policy) gains for every env."""
        kp, kd = self.facts.kp, self.facts.kd
        for i in range(self.num_envs):
            lat = None if latency_s is None else float(latency_s[i])
            self.submit(i, PDCommand(np.asarray(q_des[i], dtype=np.float64), kp, kd), lat)

    def push(self, i: int, dv: np.ndarray, at_time: float | None = None) -> None:
        """Add a root velocity change ``dv`` (m/s, world) to env ``i`` now or at ``at_time``."""
        link = self.links[i]
        t = float(self.datas[i].time) if at_time is None else at_time
        link.pushes.append((t, np.asarray(dv, dtype=np.float64)))
        link.pushes.sort(key=lambda p: p[0])

    def set_guides(self, guides: list[RootGuide | None]) -> None:
        """Each env's pelvis guide (None: none), applied at every tick until changed (a
        training hook, as ``push``: ``rgd sim`` has no such force)."""
        b = self.idx.root_body_id
        for i, g in enumerate(guides):
            self.guides[i] = g
            if g is None:
                self.datas[i].xfrc_applied[b] = 0.0

    # ------------------------------------------------------------------ stepping
    def _apply_due(self, i: int) -> None:
        """As ``G1Sim._apply_due``: the newest command due within half a tick is applied,
        older ones it overtook are discarded."""
        link = self.links[i]
        horizon = self.datas[i].time + 0.5 * self.cfg.tick_dt
        newest = None
        while link.queue and link.queue[0][0] <= horizon:
            item = heapq.heappop(link.queue)
            if item[1] > link.applied_order and (newest is None or item[1] > newest[1]):
                newest = item
        if newest is None:
            return
        cmd = newest[3]
        if cmd.damping:
            self._set_damping(i, cmd.kd.copy())
        else:
            self._write_pd(i, cmd)
            self.motor_mode[i] = _NORMAL
        link.applied_order = newest[1]
        link.applied += 1

    def _run_env(self, i: int, ticks: int) -> None:
        """``ticks`` low-level ticks of env ``i``, each as ``G1Sim.step``: due command,
        motor timeout, push, physics substeps (the checks are cheap tests first: this loop
        runs 500 times per simulated second per env)."""
        m, d, link, cfg = self.models[i], self.datas[i], self.links[i], self.cfg
        half, timeout, sub = 0.5 * cfg.tick_dt, cfg.motor_timeout_s, cfg.substeps
        step = mujoco.mj_step
        guide, root = self.guides[i], d.xfrc_applied[self.idx.root_body_id]
        for _ in range(ticks):
            if link.queue and link.queue[0][0] <= d.time + half:
                self._apply_due(i)
            if self.motor_mode[i] == _NORMAL and d.time - link.last_rx > timeout:
                self._set_damping(i)
            if link.pushes and link.pushes[0][0] <= d.time:
                _, dv = link.pushes.pop(0)
                d.qvel[0 : len(dv)] += dv
            if guide is not None:
                guide.wrench(d.qpos, d.qvel, root)
            if sub == 1:
                step(m, d)
            else:
                for _ in range(sub):
                    step(m, d)
        self.ticks[i] += ticks

    def _run_chunk(self, envs: list[int], ticks: int) -> None:
        for i in envs:
            self._run_env(i, ticks)

    def step(self, ticks: int = 1) -> None:
        """Advance every env by ``ticks`` low-level ticks (in parallel across threads)."""
        if self._pool is None:
            self._run_chunk(list(range(self.num_envs)), ticks)
            return
        futs = [self._pool.submit(self._run_chunk, c, ticks) for c in self._chunks]
        for f in futs:
            f.result()

    # ------------------------------------------------------------------ randomization hooks
    def set_friction(self, i: int, mu: float) -> None:
        """Sliding friction of every geom of env ``i`` (as ``G1Sim.set_friction``)."""
        self.models[i].geom_friction[:, 0] = mu

    def reset_friction(self, i: int) -> None:
        self.models[i].geom_friction[:, 0] = self._base_friction

    def set_kp_scale(self, i: int, scale: float | np.ndarray) -> None:
        """Motor gain error of env ``i``: applied kp = commanded kp x ``scale``."""
        self.kp_scale[i] = np.broadcast_to(
            np.asarray(scale, dtype=np.float64), (self.facts.num_joints,)
        )
        self._write_pd(i, self._pd[i])

    # ------------------------------------------------------------------ reading
    def time(self, i: int) -> float:
        return float(self.datas[i].time)

    def unstable(self, i: int) -> bool:
        """MuJoCo found the state of env ``i`` diverging (and reset it): not a usable step."""
        w = self.datas[i].warning
        return bool(w[mujoco.mjtWarning.mjWARN_BADQACC].number)

    def gather(self, ids: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """What the environments read, stacked over ``ids`` (default all). Key-body positions
        are recomputed for the current ``qpos`` (``mj_step`` leaves ``xpos`` one step behind);
        IMU and contact forces are what the step computed, as ``G1Sim.read_state`` reports."""
        ix = self.idx
        ids = np.arange(self.num_envs) if ids is None else np.asarray(ids)
        n, nj, nk = len(ids), self.facts.num_joints, len(ix.keybody_ids)
        m0 = self.models[0]
        out = {
            "qpos": np.empty((n, m0.nq)),
            "qvel": np.empty((n, m0.nv)),
            "keybody_pos": np.empty((n, nk, 3)),
            "imu_quat": np.empty((n, 4)),
            "imu_gyro": np.empty((n, 3)),
            "foot_force": np.empty((n, 2, 3)),
            "tau": np.empty((n, nj)),
            "unstable": np.zeros(n, dtype=bool),
        }
        for k, i in enumerate(ids):
            m, d = self.models[i], self.datas[i]
            s = d.sensordata
            out["imu_quat"][k] = s[ix.sensor_quat : ix.sensor_quat + 4]
            out["imu_gyro"][k] = s[ix.sensor_gyro : ix.sensor_gyro + 3]
            out["foot_force"][k] = d.cfrc_ext[ix.foot_body_ids, 3:6]
            out["tau"][k] = d.actuator_force[self._act]
            out["unstable"][k] = self.unstable(i)
            mujoco.mj_kinematics(m, d)
            out["qpos"][k] = d.qpos
            out["qvel"][k] = d.qvel
            out["keybody_pos"][k] = d.xpos[ix.keybody_ids]
        return out

    # ------------------------------------------------------------------ save / restore
    def state_dict(self) -> dict:
        """Everything needed to continue bit-identically: full integration state (with the
        solver warm start), the link queues, latency RNGs, gains and friction."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        states = []
        for m, d in zip(self.models, self.datas, strict=True):
            st = np.empty(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, st, spec)
            states.append(st)
        return {
            "states": np.stack(states),
            "friction": np.stack([m.geom_friction[:, 0].copy() for m in self.models]),
            "kp_scale": self.kp_scale.copy(),
            "pd": copy.deepcopy(self._pd),
            "motor_mode": list(self.motor_mode),
            "links": copy.deepcopy(self.links),
            "ticks": self.ticks.copy(),
            "rngs": [r.bit_generator.state for r in self.rngs],
        }

    def load_state_dict(self, s: dict) -> None:
        if len(s["states"]) != self.num_envs:
            raise ValueError(f"state has {len(s['states'])} envs, this batch {self.num_envs}")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self.kp_scale[:] = s["kp_scale"]
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_resetData(m, d)
            m.geom_friction[:, 0] = s["friction"][i]
            self._write_pd(i, s["pd"][i])  # gains into the model; ctrl comes with the state
            mujoco.mj_setState(m, d, s["states"][i], spec)
            self.rngs[i].bit_generator.state = s["rngs"][i]
        self.motor_mode = list(s["motor_mode"])
        self.links = copy.deepcopy(s["links"])
        self.ticks[:] = s["ticks"]
