"""The ``fast`` setting: per-frame differential IK with mink (QP solver daqp).

Frame tasks on the pelvis, the torso (orientation) and the feet, one key-point task for knees,
shoulders, elbows and wrists, a posture task towards the home pose, velocity damping and joint
limits (with a margin). Each frame is warm-started from the previous solution, so a few
Gauss-Newton steps suffice (more while a frame is still far off); planted feet get a much
higher weight; a limb stuck on a wrong IK branch is re-solved from other seeds.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from sim.g1_facts import G1
from sim.g1_model import home_qpos
from sim.retarget import model as gm
from sim.retarget.config import RetargetConfig
from sim.retarget.scaling import Targets

SOLVER = "daqp"


def _se3(rot: np.ndarray, pos: np.ndarray) -> mink.SE3:
    return mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot), pos)


def rot_to_quat(rot: np.ndarray) -> np.ndarray:
    """(3,3) rotation -> w x y z quaternion."""
    return mink.SO3.from_matrix(rot).wxyz.copy()


def quat_to_rot(quat: np.ndarray) -> np.ndarray:
    """w x y z quaternion -> (3,3) rotation."""
    return mink.SO3(wxyz=np.asarray(quat, float) / np.linalg.norm(quat)).as_matrix()


def initial_qpos(tg: Targets) -> np.ndarray:
    """Home joints with the root at the first pelvis target."""
    q = home_qpos()
    q[0:3] = tg.pelvis_pos[0]
    q[3:7] = rot_to_quat(tg.pelvis_rot[0])
    return q


class KeyPointsTask(mink.Task):
    """Positions of several bodies in one task (3 rows each): one Python call per solve
    instead of one frame task (6 rows, SE(3) algebra) per point."""

    def __init__(self, model, bodies: list[str], weights: list[float]):
        super().__init__(cost=np.repeat(np.asarray(weights, float), 3), gain=1.0)
        self.model = model
        self.ids = np.array([gm.body_id(model, b) for b in bodies])
        self.targets = np.zeros((len(bodies), 3))
        self._jac = np.zeros((3 * len(bodies), model.nv))

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (configuration.data.xpos[self.ids] - self.targets).ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        for i, b in enumerate(self.ids):
            mujoco.mj_jacBody(self.model, configuration.data, self._jac[3 * i : 3 * i + 3], None, b)
        return self._jac.copy()


LIMBS = ("left_leg", "right_leg", "left_arm", "right_arm")
RESEED_GAIN = 0.01  # m: a re-seed must bring the limb this much closer to be kept
RESEED_COOLDOWN = 10  # frames before a limb whose re-seed failed is tried again


class FastIK:
    """Reusable solver (building tasks once per process keeps per-clip overhead small)."""

    def __init__(self, cfg: RetargetConfig):
        self.cfg = cfg
        self.model = gm.retarget_model()
        self.conf = mink.Configuration(self.model, home_qpos())
        self.qadr = gm.qpos_adr(self.model)
        c = cfg
        self.pelvis = mink.FrameTask(gm.PELVIS, "body", c.w_pelvis, c.w_pelvis_rot)
        self.torso = mink.FrameTask(gm.TORSO, "body", 0.0, c.w_pelvis_rot)
        self.feet = [mink.FrameTask(n, "body", c.w_foot, c.w_foot_rot) for n in gm.ANKLES]
        self.parts = ("knee", "shoulder", "elbow", "hand")
        groups = (gm.KNEES, gm.SHOULDERS, gm.ELBOWS, gm.HANDS)
        weights = (c.w_knee, c.w_shoulder, c.w_elbow, c.w_hand)
        self.points = KeyPointsTask(
            self.model, [b for g in groups for b in g], [w for w in weights for _ in range(2)]
        )
        self.posture = mink.PostureTask(self.model, cost=self._posture_cost())
        self.posture.set_target(home_qpos())
        self.tasks = [self.pelvis, self.torso, *self.feet, self.points, self.posture]
        if c.w_smooth > 0:
            self.tasks.append(mink.DampingTask(self.model, cost=c.w_smooth))
        self.limits = [mink.ConfigurationLimit(self.model, min_distance_from_limits=c.limit_margin)]
        self.home = home_qpos()
        self.pelvis_id = gm.body_id(self.model, gm.PELVIS)
        self._index_limbs()

    def _posture_cost(self) -> np.ndarray:
        """Per-DoF posture weights: the joints key points barely observe (hip roll/yaw, ankle
        roll, waist, wrists) are held closer to home, which keeps the solver off branches
        that reach a target through a 170-degree hip abduction instead of hip flexion."""
        cost = np.full(self.model.nv, self.cfg.w_posture)
        for name in G1.joint_names:
            if any(k in name for k in ("hip_roll", "hip_yaw", "ankle_roll", "waist", "wrist")):
                dof = self.model.jnt_dofadr[self.model.joint(name).id]
                cost[dof] = self.cfg.w_posture_aux
        return cost

    def _index_limbs(self) -> None:
        ids = {n: gm.body_id(self.model, n) for n in (*gm.KNEES, *gm.ANKLES, *gm.ELBOWS, *gm.HANDS)}
        self.limb_checks, self.limb_qadr, self.limb_twist = [], [], []
        for side, pre in enumerate(("left_", "right_")):
            self.limb_checks.append(
                (side, [(ids[gm.KNEES[side]], "knee"), (ids[gm.ANKLES[side]], "ankle")])
            )
            self.limb_qadr.append(self._qadr_of(pre, ("hip", "knee", "ankle")))
            self.limb_twist.append(self._qadr_of(pre, ("hip",), ("roll", "yaw")))
        for side, pre in enumerate(("left_", "right_")):
            self.limb_checks.append(
                (side, [(ids[gm.ELBOWS[side]], "elbow"), (ids[gm.HANDS[side]], "hand")])
            )
            self.limb_qadr.append(self._qadr_of(pre, ("shoulder", "elbow", "wrist")))
            self.limb_twist.append(self._qadr_of(pre, ("shoulder",), ("roll", "yaw")))

    def _qadr_of(
        self, prefix: str, parts: tuple[str, ...], axes: tuple[str, ...] = ()
    ) -> np.ndarray:
        """qpos addresses of ``prefix`` joints of the given parts (and axes, if any)."""
        out = []
        for i, n in enumerate(G1.joint_names):
            words = n[len(prefix) :].split("_")
            if n.startswith(prefix) and words[0] in parts and (not axes or words[1] in axes):
                out.append(self.qadr[i])
        return np.array(out)

    def _set_frame(self, tg: Targets, t: int) -> None:
        c = self.cfg
        self.pelvis.set_target(_se3(tg.pelvis_rot[t], tg.pelvis_pos[t]))
        self.torso.set_target(_se3(tg.torso_rot[t], tg.pelvis_pos[t]))
        for k, task in enumerate(self.feet):
            planted = tg.contact[t, k]
            task.set_position_cost(c.w_foot_contact if planted else c.w_foot)
            task.set_orientation_cost(c.w_foot_rot_contact if planted else c.w_foot_rot)
            task.set_target(_se3(tg.foot_rot[t, k], tg.ankle[t, k]))
        self.points.targets[:] = np.concatenate([getattr(tg, p)[t] for p in self.parts])

    def _step(self, n: int) -> None:
        for _ in range(n):
            v = mink.solve_ik(
                self.conf, self.tasks, 1.0, SOLVER, damping=self.cfg.ik_damping,
                limits=self.limits,
            )  # fmt: skip
            self.conf.integrate_inplace(v, 1.0)

    def limb_errors(self, tg: Targets, t: int) -> np.ndarray:
        """Worst key-point error (m) of each limb at frame ``t``, in ``LIMBS`` order."""
        xp = self.conf.data.xpos
        return np.array([
            max(float(np.linalg.norm(xp[b] - getattr(tg, part)[t, side])) for b, part in checks)
            for side, checks in self.limb_checks
        ])  # fmt: skip

    def _frame_error(self, tg: Targets, t: int) -> float:
        pelvis = self.conf.data.xpos[self.pelvis_id] - tg.pelvis_pos[t]
        return max(float(np.linalg.norm(pelvis)), float(self.limb_errors(tg, t).max()))

    def _seeds(self, li: int, q: np.ndarray) -> list[np.ndarray]:
        """Restarts for limb ``li``: its home posture, and the current one with its twist
        joints (hip roll/yaw, shoulder roll/yaw) back at home (keeps flexion, drops a
        wrong abduction branch)."""
        home, twist = q.copy(), q.copy()
        home[self.limb_qadr[li]] = self.home[self.limb_qadr[li]]
        twist[self.limb_twist[li]] = self.home[self.limb_twist[li]]
        return [home, twist]

    def _reseed(self, tg: Targets, t: int) -> None:
        """A limb trapped on the wrong IK branch (e.g. an arm flipped against a joint limit
        while warm-starting) is restarted from other seeds; the best is kept if it is
        clearly closer to its targets."""
        err = self.limb_errors(tg, t)
        for li in np.flatnonzero((err > self.cfg.reseed_error) & (self._cooldown <= t)):
            best_q, best_e = self.conf.q.copy(), err[li] - RESEED_GAIN
            start = best_q.copy()
            for seed in self._seeds(li, start):
                self.conf.update(seed)
                self._step(self.cfg.reseed_iters)
                e = self.limb_errors(tg, t)[li]
                if e < best_e:
                    best_q, best_e = self.conf.q.copy(), e
            self.conf.update(best_q)
            if np.array_equal(best_q, start):
                self._cooldown[li] = t + RESEED_COOLDOWN  # same branch: wait before retrying

    def solve(self, tg: Targets) -> np.ndarray:
        """(T, nq) model qpos per target frame."""
        self.conf.update(initial_qpos(tg))
        self._cooldown = np.zeros(len(LIMBS), dtype=int)
        out = np.zeros((tg.num_frames, self.model.nq))
        for t in range(tg.num_frames):
            self._set_frame(tg, t)
            self._step(self.cfg.ik_iters_first if t == 0 else self.cfg.ik_iters)
            for _ in range(self.cfg.ik_iters_extra):  # fast motions: converge before moving on
                if self._frame_error(tg, t) < self.cfg.ik_tol:
                    break
                self._step(1)
            if self.cfg.reseed_error > 0:
                self._reseed(tg, t)
            out[t] = self.conf.q
        return out

    def split(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, nq) -> root position, root quaternion (w x y z), joints in facts order."""
        q = qpos[:, self.qadr]
        return qpos[:, 0:3].copy(), qpos[:, 3:7].copy(), np.clip(q, G1.q_lower, G1.q_upper)
