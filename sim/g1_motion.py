"""A G1 reference motion: what retargeting produces and what the teacher tracks.

Stored as ``.npz`` at 50 Hz in the robot's frame (metres, Z up, the robot faces +X), joints
in ``sim.g1_facts.JOINT_ORDER``, key bodies in ``sim.g1_facts.KEY_BODIES`` order.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.g1_facts import G1, KEY_BODIES, NUM_JOINTS, NUM_KEY_BODIES

G1_MOTION_FPS = 50.0
FORMAT_VERSION = 1


class MotionFileError(ValueError):
    """A reference-motion file that must not be used; the message names the file."""


@dataclass
class G1Motion:
    root_pos: np.ndarray  # (T, 3) m, world
    root_quat: np.ndarray  # (T, 4) w x y z
    joint_pos: np.ndarray  # (T, 23) rad
    joint_vel: np.ndarray  # (T, 23) rad/s
    keybody_pos: np.ndarray  # (T, 12, 3) m, world
    foot_contact: np.ndarray  # (T, 2) bool, left / right
    fps: float = G1_MOTION_FPS
    name: str = ""
    captions: list[str] = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.joint_pos.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    def validate(self, where: str = "", limit_tol: float = 1e-3) -> None:
        """Raise ``MotionFileError`` naming ``where`` if shapes, values or limits are wrong."""
        label = where or self.name or "motion"
        t = self.num_frames
        shapes = {
            "root_pos": (t, 3), "root_quat": (t, 4), "joint_pos": (t, NUM_JOINTS),
            "joint_vel": (t, NUM_JOINTS), "keybody_pos": (t, NUM_KEY_BODIES, 3),
            "foot_contact": (t, 2),
        }  # fmt: skip
        for k, shape in shapes.items():
            v = getattr(self, k)
            if v.shape != shape:
                raise MotionFileError(f"{label}: {k} has shape {v.shape}, expected {shape}")
            if v.dtype != bool and not np.isfinite(v).all():
                raise MotionFileError(f"{label}: {k} contains NaN or inf")
        if t < 2:
            raise MotionFileError(f"{label}: {t} frames, need at least 2")
        lo, hi = G1.q_lower - limit_tol, G1.q_upper + limit_tol
        bad = np.flatnonzero(((self.joint_pos < lo) | (self.joint_pos > hi)).any(axis=0))
        if bad.size:
            names = [G1.joint_names[i] for i in bad]
            raise MotionFileError(f"{label}: joint positions outside the limits of {names}")

    def save(self, path: str | Path) -> Path:
        """Write atomically (a temp file renamed into place), so no half-written file looks
        complete after an interruption."""
        self.validate(str(path))
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        # hidden and not ending in .npz: a leftover from a crash never matches "*.npz"
        tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "wb") as fh:
                self._write(fh)
            tmp.replace(p)
        finally:
            tmp.unlink(missing_ok=True)
        return p

    def _write(self, fh) -> None:
        np.savez_compressed(
            fh,
            root_pos=self.root_pos.astype(np.float32),
            root_quat=self.root_quat.astype(np.float32),
            joint_pos=self.joint_pos.astype(np.float32),
            joint_vel=self.joint_vel.astype(np.float32),
            keybody_pos=self.keybody_pos.astype(np.float32),
            foot_contact=self.foot_contact.astype(bool),
            fps=np.float64(self.fps),
            info=np.array(json.dumps({
                "format_version": FORMAT_VERSION, "name": self.name,
                "captions": self.captions, "meta": self.meta,
                "joint_order": list(G1.joint_names), "keybodies": list(KEY_BODIES),
            })),
        )  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> G1Motion:
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                info = json.loads(str(z["info"]))
                m = cls(
                    root_pos=z["root_pos"].astype(np.float64),
                    root_quat=z["root_quat"].astype(np.float64),
                    joint_pos=z["joint_pos"].astype(np.float64),
                    joint_vel=z["joint_vel"].astype(np.float64),
                    keybody_pos=z["keybody_pos"].astype(np.float64),
                    foot_contact=z["foot_contact"].astype(bool),
                    fps=float(z["fps"]),
                    name=info.get("name", p.stem),
                    captions=list(info.get("captions", [])),
                    meta=dict(info.get("meta", {})),
                )
        except MotionFileError:
            raise
        except Exception as e:
            raise MotionFileError(f"{p}: not a G1 motion file ({e})") from None
        if info.get("joint_order") != list(G1.joint_names):
            raise MotionFileError(f"{p}: joint order differs from the G1 facts")
        if info.get("keybodies") != list(KEY_BODIES):
            raise MotionFileError(f"{p}: key bodies differ from the G1 facts")
        m.validate(str(p))
        return m
