"""``TrackingEnv``: N G1s tracking reference motions at 50 Hz on ``G1SimBatch``.

One control step: the action becomes joint targets (around the next reference frame in
residual mode, around home otherwise; clipped to the joint range, as the low level would
refuse anything outside it), each env's command is queued with its own latency, the low level
runs 10 ticks of 2 ms (PD inside MuJoCo actuators), then rewards, terminations and
observations are computed against the reference frame reached. Finished envs are reset by
reference-state initialization at a start frame drawn by causal adaptive sampling, with fresh
domain randomization. The teacher reads ``obs`` (and the critic ``critic_obs``); the student
reads ``student_obs()`` (the 750-value history); DAgger steps the env with the student's
absolute targets (``step_targets``) and labels with ``teacher_targets(teacher_action)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from policies.observation import ACTION_SCALE, CONTROL_HZ, q_to_action, reference
from sim.batch import G1SimBatch, PDCommand
from sim.g1_facts import G1
from sim.geometry import quat_to_mat
from train.envs import observations as ob
from train.envs import rewards as rw
from train.envs.assist import reference_guides
from train.envs.cas import CausalAdaptiveSampler
from train.envs.clip_sampling import ClipSampler, family_multipliers
from train.envs.config import REWARD_TERMS, TrackingEnvConfig
from train.envs.curriculum import AssistCurriculum, TerminationCurriculum
from train.envs.motion_lib import MotionLibrary


class NonFiniteError(RuntimeError):
    """NaN or inf in a rollout; ``env`` is the first offending environment."""

    def __init__(self, what: str, env: int):
        super().__init__(f"non-finite {what} in environment {env}")
        self.what, self.env = what, env


def first_bad(x: np.ndarray) -> int | None:
    bad = ~np.isfinite(x.reshape(len(x), -1)).all(1)
    return int(np.flatnonzero(bad)[0]) if bad.any() else None


@dataclass
class StepResult:
    obs: np.ndarray  # (N, obs_dim) float32, after resets
    critic_obs: np.ndarray  # (N, critic_dim) float32, after resets
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool: failed (bootstrap with 0)
    truncated: np.ndarray  # (N,) bool: clip or episode cap reached (bootstrap)
    final_critic_obs: np.ndarray  # (N, critic_dim): before the reset, valid where done
    terms: dict[str, np.ndarray]  # unweighted reward terms per env
    episodes: list[dict] = field(default_factory=list)  # finished episodes' summaries


def teacher_action_scale(kind: str) -> np.ndarray:
    """(23,) radians per unit of teacher action (``TrackingEnvConfig.action_scale``)."""
    if kind == "effort":
        return ACTION_SCALE * G1.effort_limit / G1.kp
    return np.full(G1.num_joints, ACTION_SCALE)


class TrackingEnv:
    """Batched motion-tracking environment (see the module docstring)."""

    def __init__(self, cfg: TrackingEnvConfig, motions: MotionLibrary, rank: int = 0):
        self.cfg, self.lib = cfg, motions
        self.n = n = cfg.num_envs
        self.dt = 1.0 / CONTROL_HZ
        sim_cfg = cfg.sim
        if cfg.dr.enabled:
            sim_cfg = type(sim_cfg).model_validate(
                {**sim_cfg.model_dump(), "latency_ms": cfg.dr.latency_ms}
            )
        seed = cfg.seed + 100_003 * rank
        self.batch = G1SimBatch(n, sim_cfg, nthread=cfg.nthread, seed=seed)
        self.ticks = round(sim_cfg.lowlevel_hz / CONTROL_HZ)
        self.rng = np.random.default_rng(seed + 7)
        self.cas = CausalAdaptiveSampler(motions.length, cfg.cas, cfg.min_start_frames_left)
        mult = family_multipliers(motions.families, cfg.clip_family_weights)
        self.clips = ClipSampler(motions.length, cfg.clip_weighting, cfg.clip_failure, mult)
        self.curriculum = TerminationCurriculum(cfg.termination)
        self.assist = AssistCurriculum(cfg.assist)
        self.hist = ob.BatchHistory(n)
        nj = G1.num_joints
        self.action_scale = teacher_action_scale(cfg.action_scale)
        self.clip = np.zeros(n, dtype=np.int64)
        self.frame = np.zeros(n, dtype=np.int64)
        # False: a finished episode is left where it ended (evaluation records its last frame)
        self.auto_reset = True
        self.steps = np.zeros(n, dtype=np.int64)
        self.yaw_ref = np.zeros(n)
        self.q_des = np.tile(G1.home_q, (n, 1))
        self.raw_action = np.zeros((n, nj))
        self.raw_prev = np.zeros((n, nj))
        self.dq_prev = np.zeros((n, nj))
        self.air_time = np.zeros((n, 2))
        self.in_contact = np.ones((n, 2), dtype=bool)
        self.next_push = np.full(n, np.inf)
        self.friction = np.ones(n)
        self.kp_scale = np.ones((n, nj))
        self.ep_return = np.zeros(n)
        self.ep_terms = {k: np.zeros(n) for k in REWARD_TERMS}
        self.fixed_starts: list[tuple[int, int]] | None = None
        self.obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self.critic_obs = np.zeros((n, self.critic_dim), dtype=np.float32)
        self.reset()

    # ------------------------------------------------------------------ sizes
    @property
    def obs_dim(self) -> int:
        return self.cfg.proprio_history * ob.PROPRIO_DIM + 62 + 69

    @property
    def critic_dim(self) -> int:
        return self.obs_dim + ob.CRITIC_EXTRA_DIM

    @property
    def hold_frames(self) -> int:
        """Control steps an episode goes on past its clip's last frame (``hold_s``)."""
        return round(self.cfg.hold_s / self.dt)

    def past_end(self) -> np.ndarray:
        """(N,) bool: the env is in its hold, past its clip's last frame."""
        return self.frame > self.lib.length[self.clip] - 1

    @property
    def threshold(self) -> float:
        return self.curriculum.threshold

    # ------------------------------------------------------------------ reference lookup
    def ref(self, offset: int = 0, ids: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The reference at each env's frame + ``offset`` (clamped to its clip)."""
        ids = np.arange(self.n) if ids is None else ids
        f = np.minimum(self.frame[ids] + offset, self.lib.length[self.clip[ids]] - 1)
        g = self.lib.start[self.clip[ids]] + f
        L = self.lib
        return {
            "q": L.joint_pos[g], "dq": L.joint_vel[g], "keybody": L.keybody_pos[g],
            "root_pos": L.root_pos[g], "root_quat": L.root_quat[g],
            "root_lin_vel": L.root_lin_vel[g], "root_ang_vel": L.root_ang_vel[g],
            "rpy": L.root_rpy[g], "contact": L.foot_contact[g],
        }  # fmt: skip

    # ------------------------------------------------------------------ reset
    def set_fixed_starts(self, starts: list[tuple[int, int]] | None) -> None:
        """Evaluation: env i always starts clip ``starts[i][0]`` at frame ``starts[i][1]``."""
        self.fixed_starts = starts

    def reset(self, ids: np.ndarray | None = None) -> None:
        ids = np.arange(self.n) if ids is None else np.asarray(ids)
        for i in ids:
            self._reset_one(int(i))
        self._observe(ids, self.batch.gather(ids))

    def _draw_start(self, i: int) -> tuple[int, int]:
        if self.fixed_starts is not None:
            return self.fixed_starts[i % len(self.fixed_starts)]
        clip = self.clips.sample(self.rng)
        return clip, self.cas.sample(clip, self.rng)

    def _randomize(self, i: int) -> None:
        dr, b = self.cfg.dr, self.batch
        if dr.enabled:
            self.friction[i] = self.rng.uniform(*dr.friction)
            size = G1.num_joints if dr.per_joint_kp else 1
            self.kp_scale[i] = self.rng.uniform(*dr.kp_scale, size=size)
            self.next_push[i] = self.rng.uniform(0.0, dr.push_interval_s)
            b.set_friction(i, self.friction[i])
        else:
            self.friction[i], self.kp_scale[i], self.next_push[i] = 1.0, 1.0, np.inf
            b.reset_friction(i)
        b.kp_scale[i] = self.kp_scale[i]

    def _stands(self) -> bool:
        """Whether the next reset starts standing at home (start_pose, or a drawn share)."""
        if self.cfg.start_pose == "stand":
            return True
        p = self.cfg.stand_start_prob
        return self.fixed_starts is None and p > 0.0 and bool(self.rng.random() < p)

    def _reset_one(self, i: int) -> None:
        clip, frame = self._draw_start(i)
        stand = self._stands()
        if stand and self.fixed_starts is None:
            frame = 0  # a motion under rgd serve starts at its first frame
        self.clip[i], self.frame[i], self.steps[i] = clip, frame, 0
        self.yaw_ref[i] = self.lib.heading0[clip]
        r = {k: v[0] for k, v in self.ref(0, np.array([i])).items()}
        self._randomize(i)
        if stand:
            r = standing_state(r, self.yaw_ref[i])
        q0 = np.clip(r["q"], G1.q_lower, G1.q_upper)
        self.q_des[i] = q0
        self.batch.reset(
            i, q=r["q"], root_pos=r["root_pos"], root_quat=r["root_quat"], dq=r["dq"],
            root_lin_vel=r["root_lin_vel"], root_ang_vel=r["root_ang_vel"], ground_align=True,
            hold=PDCommand(q0, G1.kp, G1.kd),
        )  # fmt: skip
        self.raw_action[i] = self.raw_prev[i] = 0.0
        self.dq_prev[i] = r["dq"]
        self.in_contact[i] = r["contact"]
        self.air_time[i] = 0.0
        self.ep_return[i] = 0.0
        for v in self.ep_terms.values():
            v[i] = 0.0
        self.hist.reset(np.array([i]))

    # ------------------------------------------------------------------ observations
    def _observe(self, ids: np.ndarray, s: dict[str, np.ndarray]) -> None:
        """Push proprioception for ``ids`` and rebuild their teacher/critic observations."""
        ix = self.batch.idx
        q, dq = s["qpos"][:, ix.qpos_adr], s["qvel"][:, ix.dof_adr]
        last = q_to_action(self.q_des[ids])
        steps = ob.proprio_batch(q, dq, last, s["imu_gyro"], s["imu_quat"], self.yaw_ref[ids])
        self.hist.push(steps, ids)
        now, nxt = self.ref(0, ids), self.ref(1, ids)
        priv = ob.privileged(
            q, now["q"], s["keybody_pos"], now["keybody"], s["qpos"][:, 3:7], s["qvel"][:, 0:3]
        )
        refo = reference(
            nxt["q"], nxt["keybody"], nxt["root_pos"], nxt["root_quat"], nxt["root_lin_vel"],
            nxt["root_ang_vel"], nxt["rpy"], self.yaw_ref[ids],
        )  # fmt: skip
        hist = self.hist.buf[ids, -self.cfg.proprio_history :].reshape(len(ids), -1)
        obs = np.concatenate([hist, priv, refo], axis=1)
        contact = np.linalg.norm(s["foot_force"], axis=-1) > self.batch.cfg.contact_force_threshold
        extra = np.concatenate(
            [self.friction[ids, None], self.kp_scale[ids], contact.astype(np.float64)], axis=1
        )
        self.obs[ids] = obs
        self.critic_obs[ids] = np.concatenate([obs, extra], axis=1)

    def student_obs(self) -> np.ndarray:
        """(N, 750): the student's proprioception history, oldest first."""
        return self.hist.flat()

    # ------------------------------------------------------------------ actions
    def teacher_targets(self, action: np.ndarray) -> np.ndarray:
        """Absolute joint targets (N, 23) the teacher's action means (DAgger labels)."""
        a = np.clip(action, -self.cfg.action_clip, self.cfg.action_clip)
        base = self.ref(1)["q"] if self.cfg.residual else G1.home_q
        return np.clip(base + self.action_scale * a, G1.q_lower, G1.q_upper)

    def step(self, action: np.ndarray) -> StepResult:
        """One 50 Hz step with the teacher's action (raw policy output)."""
        bad = first_bad(action)
        if bad is not None:
            raise NonFiniteError("action", bad)
        a = np.clip(action, -self.cfg.action_clip, self.cfg.action_clip)
        return self.step_targets(self.teacher_targets(a), raw_action=a)

    def step_targets(self, q_des: np.ndarray, raw_action: np.ndarray | None = None) -> StepResult:
        """One 50 Hz step with absolute joint targets (e.g. the student's
        ``action_to_q(action)``); ``raw_action`` is what the action-rate terms see
        (default: the home-relative action of ``q_des``)."""
        bad = first_bad(q_des)
        if bad is not None:
            raise NonFiniteError("joint targets", bad)
        q_des = np.clip(q_des, G1.q_lower, G1.q_upper)
        self.raw_prev[:] = self.raw_action
        self.raw_action[:] = q_to_action(q_des) if raw_action is None else raw_action
        self.q_des[:] = q_des
        self.batch.submit_positions(q_des)
        self._pushes()
        self._guide()
        self.batch.step(self.ticks)
        self.frame += 1
        self.steps += 1
        s = self.batch.gather()
        return self._after_step(s)

    def _pushes(self) -> None:
        t = self.steps * self.dt
        due = np.flatnonzero(t >= self.next_push)
        v = self.cfg.dr.push_vel
        for i in due:
            self.batch.push(int(i), np.append(self.rng.uniform(-v, v, size=2), 0.0))
            self.next_push[i] += self.cfg.dr.push_interval_s

    # ------------------------------------------------------------------ rewards and resets
    def _contacts(self, s: dict) -> tuple[np.ndarray, np.ndarray]:
        """Foot contact now and touchdown (first contact) flags; air time accumulates."""
        contact = np.linalg.norm(s["foot_force"], axis=-1) > self.batch.cfg.contact_force_threshold
        touchdown = contact & ~self.in_contact
        self.air_time += self.dt * ~contact
        return contact, touchdown

    def _guide(self) -> None:
        """This control step's guides (their targets held through its low-level ticks)."""
        if self.assist.scale > 0.0:
            self.batch.set_guides(reference_guides(self.ref(0), self.cfg.assist, self.assist.scale))
        elif self.cfg.assist.enabled:
            self.batch.set_guides([None] * self.n)

    def _fallen(self, qpos: np.ndarray, r: dict) -> np.ndarray:
        """Pelvis below ``min_height_m``, or ``max_drop_m`` below the reference's, or its up
        axis ``max_tilt_rad`` from the reference's."""
        t = self.cfg.termination
        fallen = qpos[:, 2] < t.min_height_m
        if t.max_drop_m is not None:
            fallen |= r["root_pos"][:, 2] - qpos[:, 2] > t.max_drop_m
        if t.max_tilt_rad is not None:
            up, up_ref = quat_to_mat(qpos[:, 3:7])[:, :, 2], quat_to_mat(r["root_quat"])[:, :, 2]
            fallen |= np.arccos(np.clip((up * up_ref).sum(1), -1.0, 1.0)) > t.max_tilt_rad
        return fallen

    def _foot_off(self, keybody: np.ndarray, r: dict) -> np.ndarray:
        """Either foot ``max_foot_m`` or more from the reference's (off when None)."""
        lim = self.cfg.termination.max_foot_m
        if lim is None:
            return np.zeros(len(keybody), dtype=bool)
        f = list(rw.FEET)
        return np.linalg.norm(keybody[:, f] - r["keybody"][:, f], axis=-1).max(1) > lim

    def _reward_bodies(self, qpos: np.ndarray, r: dict) -> np.ndarray:
        """The reference key bodies the position rewards compare with (``body_frame``)."""
        if self.cfg.rewards.body_frame == "world":
            return r["keybody"]
        return rw.anchor_aligned(
            r["keybody"], r["root_pos"], r["root_quat"], qpos[:, 0:3], qpos[:, 3:7]
        )

    def _reward_root(self, qpos: np.ndarray, r: dict) -> np.ndarray:
        """The reference pelvis in the frame of ``_reward_bodies`` (anchor: on the robot's)."""
        if self.cfg.rewards.body_frame == "world":
            return r["root_pos"]
        return rw.anchor_point(r["root_pos"], qpos[:, 0:3])

    def _after_step(self, s: dict) -> StepResult:
        ix, n = self.batch.idx, self.n
        q, dq = s["qpos"][:, ix.qpos_adr], s["qvel"][:, ix.dof_adr]
        r = self.ref(0)
        dev = np.linalg.norm(s["keybody_pos"] - r["keybody"], axis=-1).mean(1)
        fallen = self._fallen(s["qpos"], r) | self._foot_off(s["keybody_pos"], r)
        terminated = (dev > self.threshold) | fallen | s["unstable"]
        end = self.frame >= self.lib.length[self.clip] - 1 + self.hold_frames
        cap = self.steps * self.dt >= self.cfg.max_episode_s
        truncated = (end | cap) & ~terminated
        contact, touchdown = self._contacts(s)
        x = rw.RewardInputs(
            root_lin_vel=s["qvel"][:, 0:3], ref_root_lin_vel=r["root_lin_vel"],
            root_ang_vel=s["qvel"][:, 3:6], ref_root_ang_vel=r["root_ang_vel"],
            root_pos=s["qpos"][:, 0:3], ref_root_pos=self._reward_root(s["qpos"], r),
            keybody_pos=s["keybody_pos"], ref_keybody_pos=self._reward_bodies(s["qpos"], r),
            q=q, dq=dq, dq_prev=self.dq_prev, ref_q=r["q"], ref_dq=r["dq"], tau=s["tau"],
            action=self.raw_action, action_prev=self.raw_prev, foot_force=s["foot_force"],
            air_time=self.air_time.copy(), touchdown=touchdown, ref_foot_contact=r["contact"],
            foot_contact=contact, terminated=terminated, dt=self.dt,
        )  # fmt: skip
        reward, terms = rw.compute(x, self.cfg.rewards)
        self.air_time[contact] = 0.0
        self.in_contact[:] = contact
        self.dq_prev[:] = dq
        self._observe(np.arange(n), s)
        for name, bad_arr in (("observation", self.critic_obs), ("reward", reward)):
            bad = first_bad(bad_arr)
            if bad is not None:
                raise NonFiniteError(name, bad)
        self.ep_return += reward
        for k, v in terms.items():
            self.ep_terms[k] += v
        done = terminated | truncated
        final = self.critic_obs.copy()
        episodes = [
            self._episode(int(i), bool(terminated[i]), float(dev[i])) for i in np.flatnonzero(done)
        ]
        if done.any() and self.auto_reset:
            ids = np.flatnonzero(done)
            for i in ids:
                self.clips.update(int(self.clip[i]), bool(terminated[i]))
            for i in ids[terminated[ids]]:  # a failure while holding counts at the last frame
                c = int(self.clip[i])
                self.cas.update(c, int(min(self.frame[i], self.lib.length[c] - 1)))
            self.reset(ids)
        return StepResult(
            obs=self.obs.copy(), critic_obs=self.critic_obs.copy(), reward=reward,
            terminated=terminated, truncated=truncated, final_critic_obs=final, terms=terms,
            episodes=episodes,
        )  # fmt: skip

    def _episode(self, i: int, failed: bool, dev: float) -> dict:
        steps = max(1, int(self.steps[i]))
        return {
            "clip": int(self.clip[i]), "failed": failed, "steps": steps,
            "frame": int(self.frame[i]), "return": float(self.ep_return[i]),
            "deviation": dev,
            "terms": {k: float(v[i]) / steps for k, v in self.ep_terms.items()},
        }  # fmt: skip

    # ------------------------------------------------------------------ save / restore
    def state_dict(self) -> dict:
        keys = ("clip", "frame", "steps", "yaw_ref", "q_des", "raw_action", "raw_prev",
                "dq_prev", "air_time", "in_contact", "next_push", "friction", "kp_scale",
                "ep_return", "obs", "critic_obs")  # fmt: skip
        return {
            **{k: getattr(self, k).copy() for k in keys},
            "ep_terms": {k: v.copy() for k, v in self.ep_terms.items()},
            "hist": (self.hist.buf.copy(), self.hist.filled.copy()),
            "rng": self.rng.bit_generator.state,
            "cas": self.cas.state_dict(),
            "clips": self.clips.state_dict(),
            "curriculum": self.curriculum.state_dict(),
            "assist": self.assist.state_dict(),
            "batch": self.batch.state_dict(),
        }

    def load_state_dict(self, s: dict) -> None:
        for k, v in s.items():
            if isinstance(v, np.ndarray):
                getattr(self, k)[...] = v
        for k, v in s["ep_terms"].items():
            self.ep_terms[k][:] = v
        self.hist.buf[:], self.hist.filled[:] = s["hist"]
        self.rng.bit_generator.state = s["rng"]
        self.cas.load_state_dict(s["cas"])
        if "clips" in s:  # checkpoints from before failure-weighted clips
            self.clips.load_state_dict(s["clips"])
        self.curriculum.load_state_dict(s["curriculum"])
        if "assist" in s:  # checkpoints from before the guide
            self.assist.load_state_dict(s["assist"])
        self.batch.load_state_dict(s["batch"])

    def close(self) -> None:
        self.batch.close()


def standing_state(r: dict[str, np.ndarray], yaw: float) -> dict[str, np.ndarray]:
    """The robot at rest in the home pose where reference state ``r`` stands, facing
    ``yaw``: how a motion starts under ``rgd serve`` (from IDLE), not from the clip's own
    first frame."""
    half = 0.5 * float(yaw)
    root = np.array([r["root_pos"][0], r["root_pos"][1], G1.root_height_home])
    zero3 = np.zeros(3)
    return {**r, "q": G1.home_q.copy(), "dq": np.zeros_like(r["dq"]), "root_pos": root,
            "root_quat": np.array([np.cos(half), 0.0, 0.0, np.sin(half)]),
            "root_lin_vel": zero3, "root_ang_vel": zero3.copy(),
            "contact": np.ones_like(r["contact"], dtype=bool)}  # fmt: skip
