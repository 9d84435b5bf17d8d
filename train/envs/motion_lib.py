"""The reference motions an environment tracks, flattened into arrays for batched lookup.

``MotionLibrary.from_dir`` loads ``G1Motion`` files (``rgd data build``'s ``OUT/g1/*.npz``, a
split list of it, or any folder of them); every file is validated on load and a malformed one
or one that violates the joint limits raises ``MotionFileError`` naming the file. Velocities
the files do not store (root linear velocity in the world, root angular velocity in the pelvis
frame, the convention of MuJoCo's free joint) are differentiated here once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.g1_motion import G1_MOTION_FPS, G1Motion, MotionFileError
from sim.geometry import angular_velocity_local, linear_velocity, rpy
from train.data.heldout import TRANSITION, FamilyError, kept, only, shown_families
from train.data.humanml3d import read_meta
from train.retarget.batch import G1_DIR, HML_DIR

ALL_SPLITS = "all"


def motion_paths(data: str | Path, split: str | None = None) -> list[Path]:
    """The motion files of a data folder: ``DATA/g1/<split>.txt`` names if a split is given
    and listed, else every ``*.npz`` of ``DATA/g1/`` (or of ``DATA`` itself). ``all`` (or no
    split) names every clip; a split the folder does not list while it lists others raises
    ``MotionFileError``, so a misspelt split never silently tracks every clip."""
    root = Path(data)
    g1 = root / G1_DIR if (root / G1_DIR).is_dir() else root
    if not g1.is_dir():
        raise FileNotFoundError(f"{root}: no such motion folder")
    listing = g1 / f"{split}.txt" if split and split != ALL_SPLITS else None
    if listing is not None and listing.is_file():
        names = [n.strip() for n in listing.read_text().splitlines() if n.strip()]
        paths = [g1 / f"{n}.npz" for n in names]
        missing = [str(p) for p in paths if not p.is_file()]
        if missing:
            raise MotionFileError(f"{listing}: lists missing motion files {missing[:3]}")
        return paths
    listed = sorted(p.stem for p in g1.glob("*.txt"))
    if listing is not None and listed:
        raise MotionFileError(
            f"{g1}: no split {split!r} (it lists {', '.join(listed)}; or {ALL_SPLITS!r})"
        )
    paths = sorted(p for p in g1.glob("*.npz") if not p.name.endswith(".tmp.npz"))
    if not paths:
        raise FileNotFoundError(f"{g1}: no reference motions (*.npz)")
    return paths


def motion_family(m: G1Motion) -> str:
    """A clip's motion family: ``meta.family``, else its name without the trailing index;
    "?" for a clip whose metadata says it has none (imported data)."""
    if "family" in m.meta:
        return str(m.meta["family"]) if m.meta["family"] else "?"
    return m.name.rsplit("_", 1)[0]


def motion_shown(m: G1Motion, data: str | Path) -> tuple[str, ...]:
    """Every family a clip shows (``heldout.shown_families``): ``meta.shown`` as ``rgd data
    build`` writes it, else, for a transition built before it did, its parts read from the
    human clip it was retargeted from (``DATA/humanml3d/meta``), else its own family."""
    if "shown" in m.meta:
        return tuple(m.meta["shown"])
    own = motion_family(m)
    clip = (m.meta.get("source") or {}).get("clip")
    if own != TRANSITION or not clip:
        return (own,)
    return shown_families(read_meta(Path(data) / HML_DIR, clip)) or (own,)


def select_motions(
    data: str | Path,
    split: str | None = None,
    max_clips: int | None = None,
    exclude_families: tuple[str, ...] = (),
    families: tuple[str, ...] = (),
) -> list[tuple[Path, G1Motion]]:
    """The files and motions a run uses, in order: the split's clips without those of
    ``exclude_families`` and, if ``families`` is given, only those of ``families``
    (``MotionFileError`` if either is invalid for the data), then the first ``max_clips``."""
    paths = motion_paths(data, split)
    if not exclude_families and not families:
        return [(p, G1Motion.load(p)) for p in paths[:max_clips]]
    pairs = [(p, G1Motion.load(p)) for p in paths]
    where = f"{data} ({split or ALL_SPLITS})"
    try:
        pairs = kept(pairs, lambda pm: motion_family(pm[1]), exclude_families, where,
                     lambda pm: motion_shown(pm[1], data))  # fmt: skip
        pairs = only(pairs, lambda pm: motion_family(pm[1]), families, where)
    except FamilyError as e:
        raise MotionFileError(str(e)) from None
    return pairs[:max_clips]


def time_scaled(m: G1Motion, speed: float) -> G1Motion:
    """``m`` played at ``speed`` (0.5: half as fast, twice as long), resampled at its own fps:
    positions interpolated, quaternions normalized-lerped on the short arc, joint velocities
    scaled, contacts from the nearest frame. A slower copy of a hard clip; it is easier only
    if the clip is balanced (a slowed unbalanced step holds its single support longer)."""
    if not 0.0 < speed <= 1.0:
        raise ValueError(f"{m.name}: speed {speed} outside (0, 1]")
    t = m.num_frames
    u = np.arange(round((t - 1) / speed) + 1) * speed  # source frame of each new frame
    u = np.minimum(u, t - 1)
    i0 = np.minimum(np.floor(u).astype(int), t - 2) if t > 1 else np.zeros(len(u), int)
    i1, w = np.minimum(i0 + 1, t - 1), u - i0
    lerp = lambda x: x[i0] + (x[i1] - x[i0]) * w.reshape(-1, *([1] * (x.ndim - 1)))  # noqa: E731
    q0, q1 = m.root_quat[i0], m.root_quat[i1]
    q1 = np.where((q0 * q1).sum(1, keepdims=True) < 0.0, -q1, q1)
    quat = q0 + (q1 - q0) * w[:, None]
    return G1Motion(
        root_pos=lerp(m.root_pos), root_quat=quat / np.linalg.norm(quat, axis=1, keepdims=True),
        joint_pos=lerp(m.joint_pos), joint_vel=lerp(m.joint_vel) * speed,
        keybody_pos=lerp(m.keybody_pos), foot_contact=m.foot_contact[np.rint(u).astype(int)],
        fps=m.fps, name=f"{m.name}@{speed:g}x", captions=list(m.captions),
        meta={**m.meta, "family": motion_family(m), "speed": speed},
    )  # fmt: skip


def with_slowed_copies(
    motions: list[G1Motion], speeds: tuple[float, ...], families: tuple[str, ...]
) -> list[G1Motion]:
    """``motions`` followed by a copy of each clip of ``families`` at each of ``speeds``;
    ``MotionFileError`` when there is something to slow down but no clip of those families."""
    if not speeds:
        return motions
    chosen = [m for m in motions if motion_family(m) in set(families)]
    if not chosen:
        present = sorted({motion_family(m) for m in motions})
        raise MotionFileError(f"no clips of the families {list(families)} to slow down "
                              f"(families present: {', '.join(present)})")  # fmt: skip
    return motions + [time_scaled(m, s) for s in speeds for m in chosen]


@dataclass
class MotionLibrary:
    """All clips concatenated: per-frame arrays of length F and per-clip offsets."""

    names: list[str]
    families: list[str]
    start: np.ndarray  # (C,) first global frame of each clip
    length: np.ndarray  # (C,) frames per clip
    fps: float
    root_pos: np.ndarray  # (F, 3) world
    root_quat: np.ndarray  # (F, 4)
    root_lin_vel: np.ndarray  # (F, 3) world
    root_ang_vel: np.ndarray  # (F, 3) pelvis frame
    root_rpy: np.ndarray  # (F, 3)
    joint_pos: np.ndarray  # (F, 23)
    joint_vel: np.ndarray  # (F, 23)
    keybody_pos: np.ndarray  # (F, 12, 3) world
    foot_contact: np.ndarray  # (F, 2) bool
    heading0: np.ndarray  # (C,) yaw of each clip's first frame

    @property
    def num_clips(self) -> int:
        return len(self.names)

    @property
    def duration_s(self) -> np.ndarray:
        return self.length / self.fps

    @classmethod
    def from_motions(cls, motions: list[G1Motion]) -> MotionLibrary:
        if not motions:
            raise ValueError("no reference motions")
        for m in motions:
            if abs(m.fps - G1_MOTION_FPS) > 1e-6:
                raise MotionFileError(f"{m.name}: {m.fps} fps, the envs need {G1_MOTION_FPS}")
        dt = 1.0 / G1_MOTION_FPS
        cat = lambda f: np.concatenate([f(m) for m in motions])  # noqa: E731
        length = np.array([m.num_frames for m in motions])
        quat = cat(lambda m: m.root_quat / np.linalg.norm(m.root_quat, axis=1, keepdims=True))
        return cls(
            names=[m.name for m in motions],
            families=[motion_family(m) for m in motions],
            start=np.concatenate([[0], np.cumsum(length)[:-1]]),
            length=length,
            fps=G1_MOTION_FPS,
            root_pos=cat(lambda m: m.root_pos),
            root_quat=quat,
            root_lin_vel=cat(lambda m: linear_velocity(m.root_pos, dt)),
            root_ang_vel=cat(lambda m: angular_velocity_local(m.root_quat, dt)),
            root_rpy=rpy(quat),
            joint_pos=cat(lambda m: m.joint_pos),
            joint_vel=cat(lambda m: m.joint_vel),
            keybody_pos=cat(lambda m: m.keybody_pos),
            foot_contact=cat(lambda m: m.foot_contact.astype(bool)),
            heading0=np.array([rpy(m.root_quat[0])[2] for m in motions]),
        )

    @classmethod
    def from_dir(
        cls,
        data: str | Path,
        split: str | None = None,
        max_clips: int | None = None,
        exclude_families: tuple[str, ...] = (),
        families: tuple[str, ...] = (),
    ) -> MotionLibrary:
        return cls.from_motions(
            [m for _, m in select_motions(data, split, max_clips, exclude_families, families)]
        )

    def subset(self, keep: list[int]) -> MotionLibrary:
        """The library of the clips ``keep`` (e.g. those the error filter kept)."""
        frames = np.concatenate(
            [np.arange(self.start[c], self.start[c] + self.length[c]) for c in keep]
        )
        length = self.length[keep]
        per_frame = {
            k: getattr(self, k)[frames]
            for k in ("root_pos", "root_quat", "root_lin_vel", "root_ang_vel", "root_rpy",
                      "joint_pos", "joint_vel", "keybody_pos", "foot_contact")
        }  # fmt: skip
        return MotionLibrary(
            names=[self.names[c] for c in keep],
            families=[self.families[c] for c in keep],
            start=np.concatenate([[0], np.cumsum(length)[:-1]]),
            length=length,
            fps=self.fps,
            heading0=self.heading0[keep],
            **per_frame,
        )
