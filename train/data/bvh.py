"""BVH motion capture -> HumanML3D clips.

Parses any BVH (hierarchy, offsets, per-joint channel lists in any order, frame time), runs
forward kinematics, maps the skeleton onto HumanML3D's 22 joints by name (CMU, CMU
``cgspeed``, Mixamo / HumanIK / LAFAN, SMPL, 3ds Max Biped and Unreal conventions, or a user's
JSON mapping), resamples to 20 fps (slerp of joint rotations), converts units to metres and
Z-up files to Y-up, and writes HumanML3D format: the clip put on the floor facing +Z, as
HumanML3D's own processing does, with captions from a labels file or the file name.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from sim.human_features import FEET_THRESHOLD, joints_to_features
from sim.human_skeleton import BONE_LENGTHS, FPS, JOINT_NAMES, MIRROR, NUM_JOINTS, PARENTS
from train.data.humanml3d import clip_complete, save_text, write_clip, write_split


class BVHError(ValueError):
    """A BVH file that can't be read or mapped; the message says why."""


# --------------------------------------------------------------------------- parsing


@dataclass
class BVH:
    names: list[str]  # joints, then end sites ("<parent>_end")
    parents: list[int]
    offsets: np.ndarray  # (J, 3) in file units
    channels: list[list[str]]  # per joint, e.g. ["Xposition", ..., "Zrotation"]
    motion: np.ndarray  # (F, C) channel values
    frame_time: float  # s

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time


def parse_bvh(text: str) -> BVH:
    tok = text.split()
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    i = 0
    if not tok or tok[0].upper() != "HIERARCHY":
        raise BVHError("not a BVH file (no HIERARCHY)")
    i = 1
    while i < len(tok) and tok[i].upper() != "MOTION":
        t = tok[i]
        if t.upper() in ("ROOT", "JOINT"):
            names.append(tok[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            i += 2
        elif t.upper() == "END":  # End Site
            names.append(f"{names[stack[-1]]}_end")
            parents.append(stack[-1])
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            i += 2
        elif t == "{":
            stack.append(len(names) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t.upper() == "OFFSET":
            offsets[-1] = [float(v) for v in tok[i + 1 : i + 4]]
            i += 4
        elif t.upper() == "CHANNELS":
            n = int(tok[i + 1])
            channels[-1] = tok[i + 2 : i + 2 + n]
            i += 2 + n
        else:
            raise BVHError(f"unexpected token {t!r} in the hierarchy")
    if not names:
        raise BVHError("no joints in the hierarchy")
    try:
        j = i + 1
        if tok[j].rstrip(":").upper() != "FRAMES":
            raise BVHError("no 'Frames:' line")
        frames = int(tok[j + 1])
        ft_at = j + 2
        if tok[ft_at].upper() == "FRAME" and tok[ft_at + 1].upper().startswith("TIME"):
            frame_time = float(tok[ft_at + 2])
            data = tok[ft_at + 3 :]
        else:
            raise BVHError("no 'Frame Time:' line")
    except (IndexError, ValueError) as e:
        raise BVHError(f"bad MOTION header ({e})") from None
    n_ch = sum(len(c) for c in channels)
    if frame_time <= 0:
        raise BVHError(f"frame time {frame_time} s is not positive")
    if frames < 1 or len(data) < frames * n_ch:
        raise BVHError(f"{len(data)} values for {frames} frames of {n_ch} channels")
    motion = np.asarray(data[: frames * n_ch], dtype=np.float64).reshape(frames, n_ch)
    return BVH(names, parents, np.asarray(offsets), channels, motion, frame_time)


def read_bvh(path: str | Path) -> BVH:
    return parse_bvh(Path(path).read_text(encoding="utf-8", errors="replace"))


# --------------------------------------------------------------------------- kinematics


def local_motion(bvh: BVH) -> tuple[Rotation, np.ndarray]:
    """Per frame and joint: local rotations (F*J, scipy) and translations (F, J, 3)."""
    f, j = len(bvh.motion), len(bvh.names)
    trans = np.broadcast_to(bvh.offsets, (f, j, 3)).copy()
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (f, j, 1))
    col = 0
    for k, chans in enumerate(bvh.channels):
        vals = bvh.motion[:, col : col + len(chans)]
        col += len(chans)
        rot_axes = "".join(c[0].upper() for c in chans if c.lower().endswith("rotation"))
        rot_idx = [i for i, c in enumerate(chans) if c.lower().endswith("rotation")]
        for i, c in enumerate(chans):
            if c.lower().endswith("position"):
                trans[:, k, "xyz".index(c[0].lower())] = vals[:, i]
        if rot_axes:
            quats[:, k] = Rotation.from_euler(rot_axes, vals[:, rot_idx], degrees=True).as_quat()
    return Rotation.from_quat(quats.reshape(-1, 4)), trans


def forward_kinematics(bvh: BVH, rot: Rotation, trans: np.ndarray) -> np.ndarray:
    """Global joint positions (F, J, 3) from local rotations and translations."""
    f, j = trans.shape[:2]
    mats = rot.as_matrix().reshape(f, j, 3, 3)
    g_rot = np.zeros_like(mats)
    pos = np.zeros((f, j, 3))
    for k, p in enumerate(bvh.parents):
        if p < 0:
            g_rot[:, k], pos[:, k] = mats[:, k], trans[:, k]
        else:
            g_rot[:, k] = g_rot[:, p] @ mats[:, k]
            pos[:, k] = pos[:, p] + np.einsum("fij,fj->fi", g_rot[:, p], trans[:, k])
    return pos


def resample(bvh: BVH, fps: float = FPS) -> np.ndarray:
    """Global positions at ``fps``: rotations slerped, translations interpolated linearly."""
    rot, trans = local_motion(bvh)
    f, j = trans.shape[:2]
    t_src = np.arange(f) * bvh.frame_time
    t_out = np.arange(0.0, t_src[-1] + 1e-9, 1.0 / fps)
    if f == 1:
        return forward_kinematics(bvh, rot, trans)
    quats = rot.as_quat().reshape(f, j, 4)
    out_q = np.zeros((len(t_out), j, 4))
    for k in range(j):
        out_q[:, k] = Slerp(t_src, Rotation.from_quat(quats[:, k]))(t_out).as_quat()
    out_t = np.stack(
        [
            np.stack([np.interp(t_out, t_src, trans[:, k, a]) for a in range(3)], -1)
            for k in range(j)
        ],
        1,
    )
    return forward_kinematics(bvh, Rotation.from_quat(out_q.reshape(-1, 4)), out_t)


# --------------------------------------------------------------------------- name mapping

# per HumanML3D joint, candidate normalised names; {side}: left/right, {s}: l/r
_PROFILES: dict[str, dict[str, tuple[str, ...]]] = {
    "cmu": {
        "pelvis": ("hips",),
        "hip": ("{side}hip",),
        "knee": ("{side}knee",),
        "ankle": ("{side}ankle",),
        "foot": ("{side}toe", "{side}ankleend"),
        "spine1": ("lowerback",),
        "spine2": ("chest",),
        "spine3": ("chest2",),
        "neck": ("neck", "lowerneck"),
        "head": ("head",),
        "collar": ("{side}collar",),
        "shoulder": ("{side}shoulder",),
        "elbow": ("{side}elbow",),
        "wrist": ("{side}wrist",),
    },
    "cmu_cgspeed": {
        "pelvis": ("hips",),
        "hip": ("{side}upleg",),
        "knee": ("{side}leg",),
        "ankle": ("{side}foot",),
        "foot": ("{side}toebase", "{side}footend"),
        "spine1": ("lowerback",),
        "spine2": ("spine",),
        "spine3": ("spine1",),
        "neck": ("neck",),
        "head": ("head",),
        "collar": ("{side}shoulder",),
        "shoulder": ("{side}arm",),
        "elbow": ("{side}forearm",),
        "wrist": ("{side}hand",),
    },
    "mixamo": {
        "pelvis": ("hips",),
        "hip": ("{side}upleg",),
        "knee": ("{side}leg",),
        "ankle": ("{side}foot",),
        "foot": ("{side}toebase", "{side}toe", "{side}footend"),
        "spine1": ("spine",),
        "spine2": ("spine1",),
        "spine3": ("spine2",),
        "neck": ("neck",),
        "head": ("head",),
        "collar": ("{side}shoulder",),
        "shoulder": ("{side}arm",),
        "elbow": ("{side}forearm",),
        "wrist": ("{side}hand",),
    },
    "smpl": {
        "pelvis": ("pelvis", "hips", "root"),
        "hip": ("{side}hip", "{s}hip"),
        "knee": ("{side}knee", "{s}knee"),
        "ankle": ("{side}ankle", "{s}ankle"),
        "foot": ("{side}foot", "{s}foot"),
        "spine1": ("spine1",),
        "spine2": ("spine2",),
        "spine3": ("spine3",),
        "neck": ("neck",),
        "head": ("head",),
        "collar": ("{side}collar", "{s}collar"),
        "shoulder": ("{side}shoulder", "{s}shoulder"),
        "elbow": ("{side}elbow", "{s}elbow"),
        "wrist": ("{side}wrist", "{s}wrist"),
    },
    "biped": {
        "pelvis": ("pelvis",),
        "hip": ("{s}thigh",),
        "knee": ("{s}calf",),
        "ankle": ("{s}foot",),
        "foot": ("{s}toe0", "{s}toe0end"),
        "spine1": ("spine",),
        "spine2": ("spine1",),
        "spine3": ("spine2",),
        "neck": ("neck",),
        "head": ("head",),
        "collar": ("{s}clavicle",),
        "shoulder": ("{s}upperarm",),
        "elbow": ("{s}forearm",),
        "wrist": ("{s}hand",),
    },
    "unreal": {
        "pelvis": ("pelvis",),
        "hip": ("thigh{s}",),
        "knee": ("calf{s}",),
        "ankle": ("foot{s}",),
        "foot": ("ball{s}",),
        "spine1": ("spine01",),
        "spine2": ("spine02",),
        "spine3": ("spine03",),
        "neck": ("neck01", "neck"),
        "head": ("head",),
        "collar": ("clavicle{s}",),
        "shoulder": ("upperarm{s}",),
        "elbow": ("lowerarm{s}",),
        "wrist": ("hand{s}",),
    },
}


def normalize_name(name: str) -> str:
    """``"mixamorig:LeftUpLeg"`` -> ``"leftupleg"``; ``"Bip01 L Thigh"`` -> ``"lthigh"``."""
    n = name.split(":")[-1].split("|")[-1]
    n = re.sub(r"^(bip0*1|bip)[\s_]*", "", n, flags=re.I)
    return re.sub(r"[^a-z0-9]", "", n.lower())


def _candidates(profile: dict, joint: str) -> tuple[str, ...]:
    side = "left" if joint.startswith("left_") else "right" if joint.startswith("right_") else ""
    key = joint.split("_", 1)[1] if side else joint
    pats = profile[key]
    return tuple(p.format(side=side, s=side[:1]) for p in pats)


def map_joints(bvh: BVH, user: dict[str, str] | None = None) -> tuple[dict[str, int], str]:
    """HumanML3D joint -> BVH joint index, by the naming profile that matches best, with a
    user's mapping (HumanML3D name -> BVH name) taking precedence."""
    norm = {normalize_name(n): i for i, n in enumerate(bvh.names)}
    best, best_name = {}, ""
    for pname, prof in _PROFILES.items():
        found = {}
        for j in JOINT_NAMES:
            for c in _candidates(prof, j):
                if c in norm:
                    found[j] = norm[c]
                    break
        if len(found) > len(best):
            best, best_name = found, pname
    if user:
        exact = {n: i for i, n in enumerate(bvh.names)}
        for j, n in user.items():
            if j not in JOINT_NAMES:
                raise BVHError(f"mapping names an unknown HumanML3D joint {j!r}")
            if n not in exact and normalize_name(n) not in norm:
                raise BVHError(f"mapping names joint {n!r}, which the file does not have")
            best[j] = exact.get(n, norm.get(normalize_name(n)))
        best_name = f"{best_name}+user" if best_name else "user"
    return best, best_name


# --------------------------------------------------------------------------- to HumanML3D joints

UNIT_SCALES = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu_asf": 0.0254 / 0.45,
    "dm": 0.1,
}
_STD_HEIGHT = float(
    sum(BONE_LENGTHS[[3, 6, 9, 12, 15]]) + sum(BONE_LENGTHS[[2, 5, 8]])
)  # head joint above ankle


def _fill_missing(pos: dict[int, np.ndarray]) -> None:
    """Place joints the file lacks (or has on top of their parent) along their bone chain,
    with the standard skeleton's proportions: spine joints between pelvis and neck, a collar
    between spine3 and its shoulder."""
    chains = ((0, 3, 6, 9, 12), (9, 13, 16), (9, 14, 17))
    for chain in chains:
        for k, j in enumerate(chain[1:-1], start=1):
            p = pos.get(chain[k - 1])
            if j in pos and p is not None and np.median(np.linalg.norm(pos[j] - p, axis=-1)) > 0.01:
                continue
            nxt = next((c for c in chain[k + 1 :] if c in pos), None)
            if p is None or nxt is None:
                continue
            rest = chain[k : chain.index(nxt) + 1]
            a = BONE_LENGTHS[j] / sum(BONE_LENGTHS[list(rest)])
            pos[j] = p + a * (pos[nxt] - p)


def to_hml_joints(bvh: BVH, mapping: dict[str, int], scale: float, up: str = "auto") -> np.ndarray:
    """(F', 22, 3) HumanML3D joints at 20 fps, in metres, Y up (not yet on the floor)."""
    g = resample(bvh) * scale
    pos = {JOINT_NAMES.index(j): g[:, i] for j, i in mapping.items()}
    _fill_missing(pos)
    missing = [JOINT_NAMES[j] for j in range(NUM_JOINTS) if j not in pos]
    if missing:
        raise BVHError(f"no joint found for {missing}")
    joints = np.stack([pos[j] for j in range(NUM_JOINTS)], axis=1)
    short = [
        JOINT_NAMES[j]
        for j in range(1, NUM_JOINTS)
        if np.median(np.linalg.norm(joints[:, j] - joints[:, PARENTS[j]], axis=-1)) < 0.005
    ]
    if short:
        raise BVHError(f"joints mapped onto their parent (zero-length bones): {short}")
    return _y_up(joints, up)


def _y_up(joints: np.ndarray, up: str) -> np.ndarray:
    if up == "auto":
        d = (joints[:, 15] - joints[:, 0]).mean(0)
        up = ("x", "y", "z")[int(np.argmax(np.abs(d)))]
        up = up if d["xyz".index(up)] > 0 else "-" + up
    conv = {
        "y": lambda j: j,
        "-y": lambda j: j * [1, -1, -1],
        "z": lambda j: j[..., [0, 2, 1]] * [1, 1, -1],
        "-z": lambda j: j[..., [0, 2, 1]] * [1, -1, 1],
        "x": lambda j: j[..., [2, 0, 1]],
        "-x": lambda j: j[..., [2, 0, 1]] * [1, -1, -1],
    }
    if up not in conv:
        raise BVHError(f"unknown up axis {up!r}")
    return conv[up](joints)


def guess_scale(bvh: BVH, mapping: dict[str, int], units: str | float = "auto") -> float:
    """Metres per file unit: given, or the standard unit that makes the body human-sized."""
    if not isinstance(units, str):
        return float(units)
    if units != "auto":
        if units not in UNIT_SCALES:
            raise BVHError(f"unknown units {units!r}; known: {sorted(UNIT_SCALES)}")
        return UNIT_SCALES[units]
    rest = np.zeros((len(bvh.names), 3))
    for k, p in enumerate(bvh.parents):
        rest[k] = bvh.offsets[k] + (rest[p] if p >= 0 else 0.0)
    need = ("head", "right_ankle")
    if not all(n in mapping for n in need):
        raise BVHError("can't tell the units: no head or ankle joint mapped")
    h = np.linalg.norm(rest[mapping["head"]] - rest[mapping["right_ankle"]])
    ratios = {u: h * s / _STD_HEIGHT for u, s in UNIT_SCALES.items()}
    u = min(ratios, key=lambda k: abs(np.log(max(ratios[k], 1e-9))))
    if not 0.6 < ratios[u] < 1.6:
        raise BVHError(f"unknown units: a body {h:g} units tall fits none of {sorted(UNIT_SCALES)}")
    return UNIT_SCALES[u]


def facing_fix(joints: np.ndarray) -> tuple[np.ndarray, bool]:
    """Mirror a skeleton whose left and right are swapped (left-handed files): seen from the
    hips and shoulders it faces one way, while its toes point the other."""
    from sim.human_features import place_on_ground

    g = place_on_ground(joints)
    toes = (g[0, [10, 11]] - g[0, [7, 8]])[:, 2].mean()
    if toes >= 0:
        return joints, False
    m = joints[:, list(MIRROR)].copy()
    m[..., 0] *= -1
    return m, True


# --------------------------------------------------------------------------- labels and import


def read_labels(path: str | Path) -> dict[str, list[str]]:
    """Captions per clip from a CSV (``file,caption[,caption...]``, a row per caption or
    several captions per row; header optional) or a JSON (``{file: caption or [captions]}``
    or a list of ``{"file": ..., "caption"/"captions": ...}``). Keys are file stems."""
    p = Path(path)
    out: dict[str, list[str]] = {}

    def add(key: str, caps) -> None:
        caps = [caps] if isinstance(caps, str) else list(caps)
        out.setdefault(Path(str(key)).stem, []).extend(c.strip() for c in caps if str(c).strip())

    if p.suffix.lower() == ".json":
        data = json.loads(p.read_text())
        items = (
            data.items()
            if isinstance(data, dict)
            else ((d.get("file"), d.get("captions", d.get("caption", []))) for d in data)
        )
        for k, v in items:
            add(k, v)
    else:
        rows = list(csv.reader(p.read_text(encoding="utf-8").splitlines()))
        if rows and rows[0] and rows[0][0].strip().lower() in ("file", "filename", "name", "clip"):
            rows = rows[1:]
        for r in rows:
            if len(r) >= 2:
                add(r[0].strip(), r[1:])
    return out


def caption_from_name(stem: str) -> str:
    """``131_01_start_walk_stop`` -> ``start walk stop``."""
    words = [w for w in re.split(r"[\s_\-\.]+", stem) if w and not w.isdigit()]
    words = [re.sub(r"(?<=[a-z])(?=[A-Z])", " ", w).lower() for w in words]
    return " ".join(words) or stem


@dataclass
class ImportReport:
    out_dir: str
    imported: list[dict] = field(default_factory=list)  # name, file, frames, profile, scale, ...
    skipped: list[str] = field(default_factory=list)  # already complete (resume)
    rejected: list[dict] = field(default_factory=list)  # file, reason


def convert_bvh(
    path: str | Path,
    mapping: dict[str, str] | None = None,
    units: str | float = "auto",
    up: str = "auto",
) -> tuple[np.ndarray, dict]:
    """One BVH file -> (F, 22, 3) HumanML3D joints at 20 fps on the floor facing +Z, and facts."""
    bvh = read_bvh(path)
    idx, profile = map_joints(bvh, mapping)
    scale = guess_scale(bvh, idx, units)
    joints = to_hml_joints(bvh, idx, scale, up)
    joints, mirrored = facing_fix(joints)
    if len(joints) < 3:
        raise BVHError(f"only {len(joints)} frames at 20 fps")
    info = {
        "profile": profile,
        "scale": scale,
        "source_fps": round(bvh.fps, 4),
        "source_frames": len(bvh.motion),
        "mirrored_fix": mirrored,
        "joints_mapped": len(idx),
    }
    return joints, info


def import_bvh_dir(
    src_dir: str | Path,
    out_dir: str | Path,
    labels: str | Path | dict[str, list[str]] | None = None,
    mapping: str | Path | dict[str, str] | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    units: str | float = "auto",
) -> ImportReport:
    """Convert every ``*.bvh`` under ``src_dir`` into a HumanML3D folder ``out_dir``.

    Captions come from ``labels`` (a file, see ``read_labels``, or a dict) or the file name;
    ``mapping`` is a JSON file or dict of HumanML3D joint -> BVH joint names. Files that fail
    are listed with the reason and the import goes on; finished clips are kept on re-runs.
    Writes ``all.txt`` and ``train.txt`` (every clip) for HumanML3D loaders.
    """
    src, out = Path(src_dir), Path(out_dir)
    caps = labels if isinstance(labels, dict) else (read_labels(labels) if labels else {})
    user = json.loads(Path(mapping).read_text()) if isinstance(mapping, (str, Path)) else mapping
    files = sorted(src.rglob("*.bvh")) + sorted(src.rglob("*.BVH"))
    rep = ImportReport(str(out))
    names = []
    for k, f in enumerate(files):
        name = re.sub(r"[^A-Za-z0-9_\-]", "_", f.stem)
        try:
            if clip_complete(out, name, meta=True):
                rep.skipped.append(name)
                names.append(name)
                continue
            joints, info = convert_bvh(f, user, units)
            captions = caps.get(f.stem) or caps.get(f.name) or [caption_from_name(f.stem)]
            feats = joints_to_features(joints, feet_threshold=FEET_THRESHOLD)
            meta = {"source": "bvh", "file": str(f), "family": None, "frames": len(feats), **info}
            write_clip(out, name, feats, captions, meta=meta)
            rep.imported.append({"name": name, **meta})
            names.append(name)
        except (BVHError, ValueError, OSError) as e:
            rep.rejected.append({"file": str(f), "reason": str(e)})
        if progress is not None:
            progress(k + 1, len(files), f.name)
    if names:
        write_split(out, "all", names)
        write_split(out, "train", names)
    save_text(
        out / "bvh_import.json",
        json.dumps(
            {"imported": rep.imported, "rejected": rep.rejected, "skipped": rep.skipped}, indent=2
        )
        + "\n",
    )
    return rep
