"""The ``phc`` setting: the explicit-pipeline baseline, a whole-clip optimization in the
style of PHC's retargeting (Luo et al.): the G1's joint angles and root pose for every frame
are optimized jointly with Adam for a fixed number of iterations (1000) against the scaled
key points, through differentiable forward kinematics of the same MuJoCo model; with
acceleration smoothness, planted-foot velocity, ground and joint-limit (projection) terms.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from sim.g1_facts import G1
from sim.retarget import model as gm
from sim.retarget.config import RetargetConfig
from sim.retarget.scaling import Targets

DT = torch.float32


def _mat(quat: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, quat)
    return m.reshape(3, 3)


def axis_angle_to_mat(w: torch.Tensor) -> torch.Tensor:
    """(…,3) rotation vectors -> (…,3,3) (Rodrigues, safe at zero)."""
    theta = torch.sqrt((w * w).sum(-1, keepdim=True) + 1e-12)
    k = w / theta
    kx, ky, kz = k.unbind(-1)
    z = torch.zeros_like(kx)
    kmat = torch.stack([z, -kz, ky, kz, z, -kx, -ky, kx, z], -1).reshape(*w.shape[:-1], 3, 3)
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=w.dtype).expand_as(kmat)
    return eye + s * kmat + (1 - c) * (kmat @ kmat)


class TorchFK:
    """Forward kinematics of the retargeting model's tree, batched over frames."""

    def __init__(self, model: mujoco.MjModel | None = None):
        m = model or gm.retarget_model()
        self.names = [m.body(b).name for b in range(m.nbody)]
        self.parent = [int(m.body_parentid[b]) for b in range(m.nbody)]
        self.pos = torch.tensor(m.body_pos, dtype=DT)
        self.rot = torch.tensor(np.array([_mat(q) for q in m.body_quat]), dtype=DT)
        joint_of = {n: i for i, n in enumerate(G1.joint_names)}
        self.hinge: dict[int, int] = {}  # body -> index into the stacked joint rotations
        axes, qidx = [], []
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                self.hinge[int(m.jnt_bodyid[j])] = len(axes)
                axes.append(m.jnt_axis[j])
                qidx.append(joint_of[m.joint(j).name])
        ax = np.array(axes)
        z = np.zeros(len(ax))
        k = np.stack([z, -ax[:, 2], ax[:, 1], ax[:, 2], z, -ax[:, 0], -ax[:, 1], ax[:, 0], z], 1)
        self.k = torch.tensor(k.reshape(-1, 3, 3), dtype=DT)
        self.k2 = self.k @ self.k
        self.qidx = torch.tensor(qidx)
        bodies = [b for b, _ in sorted(self.hinge.items(), key=lambda x: x[1])]
        self.hinge_off = self.rot[bodies]
        self.root = gm.body_id(m, gm.PELVIS)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def __call__(self, root_p: torch.Tensor, root_r: torch.Tensor, q: torch.Tensor):
        """-> world positions (T,nbody,3) and rotations (T,nbody,3,3)."""
        t = q.shape[0]
        th = q[:, self.qidx][..., None, None]  # (T,J,1,1)
        eye = torch.eye(3, dtype=DT)
        local = self.hinge_off @ (eye + torch.sin(th) * self.k + (1 - torch.cos(th)) * self.k2)
        ps: list[torch.Tensor] = [torch.zeros(t, 3, dtype=DT)]
        rs: list[torch.Tensor] = [eye.expand(t, 3, 3)]
        for b in range(1, len(self.names)):
            if b == self.root:
                ps.append(root_p)
                rs.append(root_r)
                continue
            pp, pr = ps[self.parent[b]], rs[self.parent[b]]
            off = local[:, self.hinge[b]] if b in self.hinge else self.rot[b]
            ps.append(pp + pr @ self.pos[b])
            rs.append(pr @ off)
        return torch.stack(ps, 1), torch.stack(rs, 1)


def _point_targets(tg: Targets) -> tuple[list[str], list[np.ndarray], list[float]]:
    """Body names (or toe/heel markers), their target positions and weights."""
    toe, heel = np.array(gm.TOE), np.array(gm.HEEL)
    names, pts, ws = [gm.PELVIS], [tg.pelvis_pos], [1.0]
    groups = [(gm.HIPS, tg.hip, 1.0), (gm.KNEES, tg.knee, 1.0), (gm.ANKLES, tg.ankle, 1.5),
              (gm.SHOULDERS, tg.shoulder, 1.0), (gm.ELBOWS, tg.elbow, 1.0),
              (gm.HANDS, tg.hand, 1.2)]  # fmt: skip
    for bodies, arr, w in groups:
        for k, b in enumerate(bodies):
            names.append(b)
            pts.append(arr[:, k])
            ws.append(w)
    for k, b in enumerate(gm.ANKLES):
        for tag, off in (("toe", toe), ("heel", heel)):
            names.append(f"{b}:{tag}")
            pts.append(tg.ankle[:, k] + tg.foot_rot[:, k] @ off)
            ws.append(1.0)
    return names, pts, ws


class PHCOptimizer:
    """Whole-clip Adam optimization of root translation, root rotation and joint angles."""

    def __init__(self, cfg: RetargetConfig):
        self.cfg = cfg
        self.fk = TorchFK()
        foot_ids, soles = gm.sole_points(gm.retarget_model())
        self.foot_bodies = [int(b) for b in foot_ids]
        self.soles = torch.tensor(soles, dtype=DT)
        self.lo = torch.tensor(G1.q_lower + cfg.limit_margin, dtype=DT)
        self.hi = torch.tensor(G1.q_upper - cfg.limit_margin, dtype=DT)
        self.home = torch.tensor(G1.home_q, dtype=DT)

    def _points(self, xp, xr, names: list[str]) -> torch.Tensor:
        cols = []
        for n in names:
            body, _, tag = n.partition(":")
            b = self.fk.index(body)
            if tag:
                off = torch.tensor(gm.TOE if tag == "toe" else gm.HEEL, dtype=DT)
                cols.append(xp[:, b] + xr[:, b] @ off)
            else:
                cols.append(xp[:, b])
        return torch.stack(cols, 1)

    def loss_terms(self, root_p, root_r, q, tgt, w, names, contact) -> dict[str, torch.Tensor]:
        xp, xr = self.fk(root_p, root_r, q)
        pts = self._points(xp, xr, names)
        dist = torch.sqrt(((pts - tgt) ** 2).sum(-1) + 1e-8)
        terms = {"keypoint": dist.mul(w).mean() * len(names) / w.sum()}
        c = self.cfg
        if q.shape[0] > 2:
            acc = q[2:] - 2 * q[1:-1] + q[:-2]
            racc = root_p[2:] - 2 * root_p[1:-1] + root_p[:-2]
            terms["smooth"] = c.phc_w_smooth * ((acc**2).sum(-1) + (racc**2).sum(-1)).mean()
        sole = torch.stack(
            [xp[:, b, None] + self.soles[k] @ xr[:, b].transpose(1, 2)
             for k, b in enumerate(self.foot_bodies)], 1,
        )  # (T,2,K,3)  # fmt: skip
        terms["ground"] = c.phc_w_ground * (torch.relu(-sole[..., 2]) ** 2).sum((-1, -2)).mean()
        if q.shape[0] > 1:
            v = (sole[1:] - sole[:-1]).pow(2).sum(-1).mean(-1)  # (T-1,2)
            both = contact[1:] & contact[:-1]
            terms["contact"] = c.phc_w_contact * (v * both).sum() / max(1, len(q))
        terms["posture"] = 1e-3 * ((q - self.home) ** 2).sum(-1).mean()
        return terms

    def solve(self, tg: Targets, init: np.ndarray):
        """``init``: (T, 3 + 9 + 23) root pos, root rotation matrix, joints. Returns root
        positions (T,3), root rotations (T,3,3), joints (T,23) and the loss history.
        Runs single-threaded: these small tensors gain nothing from intra-op threads, and
        the build runs one solve per worker process."""
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return self._solve(tg, init)
        finally:
            torch.set_num_threads(threads)

    def _solve(self, tg: Targets, init: np.ndarray):
        names, pts, ws = _point_targets(tg)
        tgt = torch.tensor(np.stack(pts, 1), dtype=DT)
        w = torch.tensor(ws, dtype=DT)
        contact = torch.tensor(tg.contact)
        t = tg.num_frames
        p = torch.tensor(init[:, :3], dtype=DT).requires_grad_(True)
        r0 = torch.tensor(init[:, 3:12].reshape(t, 3, 3), dtype=DT)
        dw = torch.zeros(t, 3, dtype=DT, requires_grad=True)
        q = torch.tensor(init[:, 12:], dtype=DT).requires_grad_(True)
        opt = torch.optim.Adam([p, dw, q], lr=self.cfg.phc_lr)
        n = self.cfg.phc_iters
        # cosine decay to 5 %: large early steps, then fine convergence at the end
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda i: 0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * i / n))
        )
        hist = []
        for _ in range(n):
            opt.zero_grad(set_to_none=True)
            terms = self.loss_terms(p, r0 @ axis_angle_to_mat(dw), q, tgt, w, names, contact)
            loss = sum(terms.values())
            loss.backward()
            opt.step()
            sched.step()
            with torch.no_grad():
                q.copy_(torch.maximum(torch.minimum(q, self.hi), self.lo))
            hist.append(float(loss.detach()))
        with torch.no_grad():
            rot = (r0 @ axis_angle_to_mat(dw)).numpy()
        return p.detach().numpy(), rot, q.detach().numpy(), {"loss": hist}
