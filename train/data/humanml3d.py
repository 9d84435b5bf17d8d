"""The HumanML3D dataset layout: read it, write it, and load it for training.

A HumanML3D folder holds, per clip NAME:

* ``new_joint_vecs/NAME.npy`` — (T, 263) float32 features at 20 fps (see ``features.py``),
* ``new_joints/NAME.npy`` — (T, 22, 3) joint positions recovered from those features,
* ``texts/NAME.txt`` — one caption per line, ``caption#tokens#start#end``: tokens are
  ``word/POS`` pairs separated by spaces, start/end in seconds (0.0 and 0.0: the whole clip),

plus ``Mean.npy``/``Std.npy`` (263,) and split files ``train.txt``/``val.txt``/``test.txt``
(one NAME a line). rgd adds ``meta/NAME.json`` (family, parameters, mirrored flag), which other
HumanML3D tools ignore. Every file is written atomically (a temp file renamed into place), so an
interrupted build leaves either a finished file or none; a clip is complete when all of its
files exist, which is what resuming checks.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.human_features import FEATURE_DIM, FEATURE_GROUPS, features_to_joints
from sim.human_skeleton import FPS
from train.data.heldout import shown_families

FEATS_DIR, JOINTS_DIR, TEXTS_DIR, META_DIR = "new_joint_vecs", "new_joints", "texts", "meta"
SPLITS = ("train", "val", "test")
MIN_FRAMES = 40  # HumanML3D's shortest training clip (2 s at 20 fps)


# --------------------------------------------------------------------------- captions


@dataclass(frozen=True)
class Caption:
    """One annotation line. ``start``/``end`` (s) select a part of the clip; 0/0 = all of it."""

    text: str
    tokens: tuple[str, ...] = ()
    start: float = 0.0
    end: float = 0.0

    @property
    def whole(self) -> bool:
        return self.start == 0.0 and self.end == 0.0

    def line(self) -> str:
        toks = self.tokens or tuple(pos_tokens(self.text))
        return f"{_clean(self.text)}#{' '.join(toks)}#{self.start:g}#{self.end:g}"


def _clean(text: str) -> str:
    return " ".join(text.replace("#", " ").split())


def parse_text_line(line: str) -> Caption | None:
    """``caption#tokens#start#end`` -> Caption; lenient about missing fields and NaN times."""
    parts = line.rstrip("\n").split("#")
    text = parts[0].strip()
    if not text:
        return None
    tokens = tuple(parts[1].split()) if len(parts) > 1 else ()

    def _time(i: int) -> float:
        try:
            v = float(parts[i]) if len(parts) > i and parts[i].strip() else 0.0
        except ValueError:
            return 0.0
        return 0.0 if np.isnan(v) else v

    return Caption(text, tokens, _time(2), _time(3))


def read_texts(path: str | Path) -> list[Caption]:
    """All captions of one ``texts/NAME.txt`` file (empty lines skipped)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [c for c in (parse_text_line(x) for x in lines) if c is not None]


def as_captions(captions: Iterable[str | Caption]) -> list[Caption]:
    return [c if isinstance(c, Caption) else Caption(str(c)) for c in captions]


# A small rule-based tagger for the ``word/POS`` tokens (spaCy's coarse tags, lemmatised, as
# HumanML3D stores them). Good for rgd's own captions and file-name captions; users with real
# HumanML3D data keep their original tokens.
_CLOSED = {
    "DET": "a an the this that these those his her their its some any each every another both",
    "ADP": "to with in on of at from by over into onto around up down forward backward "
    "back across through along toward towards above below behind under before after "
    "like about out off away against between near upward sideways",
    "PRON": "he she it they someone somebody person's himself herself themselves one you "
    "something him them i we me us",
    "CCONJ": "and or but then",
    "AUX": "is are was were be been being has have had does do did can will would",
    "PART": "not 's",
    "NUM": "one two three four five six seven eight nine ten several few",
    "SCONJ": "while as if because until when",
}
_VERBS = (
    "walk run jog march step sidestep turn wave raise lift reach clap punch kick squat lunge "
    "bow jump hop spin stretch look crouch dance sway circle salute move stand perform do "
    "swing rotate bend lower flip stop start take put hold extend twist shuffle skip go "
    "stride pivot throw strike duck kneel greet lean stomp trot sprint backflip leap "
    "bounce rock shift tilt glance scan salute repeat make keep come return begin"
)
_ADJ = (
    "left right both slow quick fast high low small big large brisk full half short long wide deep"
)
_ADV = "clockwise counterclockwise anticlockwise far again twice once still here there very"
_NOUNS = "person man woman figure hand arm leg foot knee head body hip waist"
_LEX: dict[str, str] = {w: t for t, ws in _CLOSED.items() for w in ws.split()}
_LEX.update({w: "VERB" for w in _VERBS.split()})
_LEX.update({w: "ADJ" for w in _ADJ.split()})
_LEX.update({w: "NOUN" for w in _NOUNS.split()})
_LEX.update({w: "ADV" for w in _ADV.split()})
_IRREGULAR = {
    "ran": "run",
    "took": "take",
    "stood": "stand",
    "went": "go",
    "came": "come",
    "made": "make",
    "kept": "keep",
    "began": "begin",
    "leapt": "leap",
    "feet": "foot",
    "knelt": "kneel",
    "held": "hold",
    "threw": "throw",
    "swung": "swing",
    "struck": "strike",
    "spun": "spin",
    "people": "person",
}


def _lemma(word: str) -> str:
    if word in _IRREGULAR:
        return _IRREGULAR[word]
    for suf, rep in (("ies", "y"), ("ing", ""), ("ed", ""), ("es", ""), ("s", "")):
        if word.endswith(suf) and len(word) > len(suf) + 2:
            stem = word[: -len(suf)] + rep
            for cand in (stem, stem + "e", stem[:-1] if stem[-1:] == stem[-2:-1] else stem):
                if _LEX.get(cand) in ("VERB", "NOUN"):
                    return cand
    return word


def pos_tokens(text: str) -> list[str]:
    """``"A man waves his right hand"`` -> ``["a/DET", "man/NOUN", "wave/VERB", ...]``."""
    out = []
    for raw in re.findall(r"[a-zA-Z']+|\d+", text.lower()):
        if raw.isdigit():
            out.append(f"{raw}/NUM")
            continue
        word = _lemma(raw)
        tag = _LEX.get(raw) or _LEX.get(word)
        if tag is None:
            after_subject = bool(out) and out[-1].endswith(("/NOUN", "/PRON"))
            if raw.endswith("ly"):
                tag = "ADV"
            elif raw.endswith(("ing", "ed")):
                tag = "VERB"
            elif after_subject and raw.endswith("s") and len(raw) > 3:  # "a person serves"
                tag, word = (
                    "VERB",
                    raw[:-2] if raw.endswith(("shes", "ches", "sses", "xes")) else raw[:-1],
                )
            else:
                tag = "NOUN"
        out.append(f"{word}/{tag}")
    return out


# --------------------------------------------------------------------------- atomic files


def _atomic(path: Path, write) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def save_npy(path: str | Path, array: np.ndarray) -> Path:
    """``np.save`` through a temp file and a rename."""
    return _atomic(Path(path), lambda fh: np.save(fh, array))


def save_text(path: str | Path, text: str) -> Path:
    return _atomic(Path(path), lambda fh: fh.write(text.encode("utf-8")))


# --------------------------------------------------------------------------- clips


@dataclass
class Clip:
    """One clip as stored: features (T, D), joints (T, 22, 3) if present, captions, metadata."""

    name: str
    features: np.ndarray
    captions: list[Caption]
    joints: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def family(self) -> str | None:
        return self.meta.get("family")


def clip_paths(root: str | Path, name: str, meta: bool = False) -> list[Path]:
    r = Path(root)
    paths = [
        r / FEATS_DIR / f"{name}.npy",
        r / JOINTS_DIR / f"{name}.npy",
        r / TEXTS_DIR / f"{name}.txt",
    ]
    return paths + ([r / META_DIR / f"{name}.json"] if meta else [])


def clip_complete(root: str | Path, name: str, meta: bool = False) -> bool:
    """All files of the clip exist (each was renamed into place only once fully written)."""
    return all(p.is_file() for p in clip_paths(root, name, meta))


def write_clip(
    root: str | Path,
    name: str,
    features: np.ndarray,
    captions: Sequence[str | Caption],
    meta: dict | None = None,
    joints: np.ndarray | None = None,
) -> Path:
    """Write one clip in HumanML3D layout (features, recovered joints, texts, rgd metadata).

    The joints default to the ones recovered from the features, as HumanML3D's own
    ``new_joints`` are. The metadata file is written last, so with ``meta`` a clip whose
    metadata exists is complete. Returns the features path.
    """
    feats = np.asarray(features, dtype=np.float32)
    if feats.ndim != 2 or not np.isfinite(feats).all():
        raise ValueError(f"{name}: features must be a finite (T, D) array, got {feats.shape}")
    caps = as_captions(captions)
    if not caps:
        raise ValueError(f"{name}: at least one caption is needed")
    j = features_to_joints(feats) if joints is None else np.asarray(joints, dtype=np.float32)
    p_feat, p_joint, p_text = clip_paths(root, name)
    save_npy(p_joint, j)
    save_text(p_text, "".join(c.line() + "\n" for c in caps))
    save_npy(p_feat, feats)
    if meta is not None:
        save_text(Path(root) / META_DIR / f"{name}.json", json.dumps(meta, sort_keys=True) + "\n")
    return p_feat


def read_meta(root: str | Path, name: str) -> dict:
    p = Path(root) / META_DIR / f"{name}.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def read_clip(root: str | Path, name: str) -> Clip:
    """Read one clip (features, captions, joints and metadata when present)."""
    p_feat, p_joint, p_text = clip_paths(root, name)
    feats = np.load(p_feat, allow_pickle=False)
    caps = read_texts(p_text) if p_text.is_file() else []
    joints = np.load(p_joint, allow_pickle=False) if p_joint.is_file() else None
    return Clip(name, feats, caps, joints, read_meta(root, name))


# --------------------------------------------------------------------------- splits and stats


def read_split(root: str | Path, split: str) -> list[str]:
    p = Path(root) / f"{split}.txt"
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no split file {split!r}")
    return [x.strip() for x in p.read_text().splitlines() if x.strip()]


def write_split(root: str | Path, split: str, names: Iterable[str]) -> Path:
    return save_text(Path(root) / f"{split}.txt", "".join(f"{n}\n" for n in names))


class FeatureStats:
    """Streaming mean/std over feature rows, finished the way HumanML3D's ``Std.npy`` is: each
    feature group shares one std (the mean of its per-dimension stds), so no group dominates
    a loss by its units."""

    def __init__(self, dim: int = FEATURE_DIM):
        self.n = 0
        self.s = np.zeros(dim)
        self.s2 = np.zeros(dim)

    def add(self, features: np.ndarray) -> None:
        f = np.asarray(features, dtype=np.float64)
        self.n += len(f)
        self.s += f.sum(0)
        self.s2 += (f**2).sum(0)

    def finish(self, groups: dict[str, slice] | None = None) -> tuple[np.ndarray, np.ndarray]:
        if self.n == 0:
            raise ValueError("no feature rows to compute a mean and std from")
        mean = self.s / self.n
        std = np.sqrt(np.maximum(self.s2 / self.n - mean**2, 0.0))
        for sl in (groups if groups is not None else FEATURE_GROUPS).values():
            std[sl] = std[sl].mean()
        std = np.where(std < 1e-8, 1.0, std)  # constant groups (e.g. always-zero contacts)
        return mean.astype(np.float32), std.astype(np.float32)


def read_mean_std(root: str | Path) -> tuple[np.ndarray, np.ndarray]:
    r = Path(root)
    return np.load(r / "Mean.npy"), np.load(r / "Std.npy")


def write_mean_std(root: str | Path, mean: np.ndarray, std: np.ndarray) -> None:
    save_npy(Path(root) / "Mean.npy", np.asarray(mean, dtype=np.float32))
    save_npy(Path(root) / "Std.npy", np.asarray(std, dtype=np.float32))


# --------------------------------------------------------------------------- loading for training


@dataclass(frozen=True)
class Rejection:
    """A clip left out of a load or build, and why."""

    name: str
    path: str
    reason: str

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}"


def check_features(
    arr: object, dim: int, min_frames: int, max_frames: int | None = None
) -> str | None:
    """Why a loaded feature array can't be used, or None if it can."""
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu":
        return f"unknown format: not a numeric array ({type(arr).__name__})"
    if arr.ndim != 2:
        return f"unknown format: array of shape {arr.shape}, expected (frames, {dim})"
    if arr.shape[1] != dim:
        return f"wrong feature size {arr.shape[1]}, expected {dim}"
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        return f"contains NaN or inf ({bad} frames)"
    if arr.shape[0] < min_frames:
        return f"{arr.shape[0]} frames, fewer than the minimum {min_frames}"
    if max_frames is not None and arr.shape[0] > max_frames:
        return f"{arr.shape[0]} frames, more than the maximum {max_frames}"
    return None


def load_features(
    path: Path, dim: int, min_frames: int, max_frames: int | None
) -> tuple[np.ndarray | None, str | None]:
    """Load a ``.npy`` feature file, or say why it can't be used (never raises)."""
    if path.suffix != ".npy":
        return None, f"unknown format: {path.suffix or 'no'} extension, expected .npy"
    if not path.is_file():
        return None, "missing feature file"
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 — any unreadable file is a rejection, not a crash
        return None, f"unknown format: not a readable .npy file ({type(e).__name__}: {e})"
    reason = check_features(arr, dim, min_frames, max_frames)
    return (None, reason) if reason else (arr.astype(np.float32), None)


@dataclass
class MotionItem:
    """What a trainer gets: features (T, D) float32, captions, the clip name and its family."""

    features: np.ndarray
    captions: list[str]
    name: str
    family: str | None = None
    texts: list[Caption] = field(default_factory=list)
    shown: tuple[str, ...] = ()  # every family the clip shows (heldout.shown_families)


class HumanML3DDataset:
    """A split of a HumanML3D folder, validated clip by clip.

    Clips with NaN, the wrong feature size, too few frames, an unreadable or unknown file
    format, or no captions are left out and listed in ``rejected`` (name, file, reason);
    the load goes on. Captions with a start/end become their own items over that part of
    the clip (named ``NAME@start-end``), as HumanML3D's loaders do.
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        *,
        min_frames: int = MIN_FRAMES,
        max_frames: int | None = None,
        feature_dim: int = FEATURE_DIM,
        normalize: bool = False,
        fps: float = FPS,
        names: Sequence[str] | None = None,
        motion_dir: str = FEATS_DIR,
    ):
        self.root = Path(root)
        self.split = split
        self.feature_dim = feature_dim
        self.fps = fps
        self.rejected: list[Rejection] = []
        self.items: list[MotionItem] = []
        self.mean: np.ndarray | None = None
        self.std: np.ndarray | None = None
        if (self.root / "Mean.npy").is_file() and (self.root / "Std.npy").is_file():
            self.mean, self.std = read_mean_std(self.root)
        if normalize and self.mean is None:
            raise FileNotFoundError(f"{self.root}: normalize=True needs Mean.npy and Std.npy")
        self.normalize = normalize
        ids = list(names) if names is not None else read_split(self.root, split)
        for name in ids:
            self._load(name, self.root / motion_dir / f"{name}.npy", min_frames, max_frames)

    def _load(self, name: str, path: Path, min_frames: int, max_frames: int | None) -> None:
        feats, reason = load_features(path, self.feature_dim, min_frames, max_frames)
        if feats is None:
            self.rejected.append(Rejection(name, str(path), reason or "unusable"))
            return
        text_path = self.root / TEXTS_DIR / f"{name}.txt"
        try:
            caps = read_texts(text_path)
        except (OSError, UnicodeDecodeError) as e:
            self.rejected.append(Rejection(name, str(text_path), f"captions unreadable ({e})"))
            return
        if not caps:
            self.rejected.append(Rejection(name, str(text_path), "no captions"))
            return
        if self.normalize:
            feats = ((feats - self.mean) / self.std).astype(np.float32)
        meta = read_meta(self.root, name)
        family, shown = meta.get("family"), shown_families(meta)
        whole = [c for c in caps if c.whole]
        if whole:
            self.items.append(
                MotionItem(feats, [c.text for c in whole], name, family, whole, shown)
            )
        for c in caps:
            if not c.whole:
                self._segment(name, feats, c, family, min_frames, max_frames, shown)

    def _segment(self, name, feats, cap: Caption, family, min_frames, max_frames, shown=()) -> None:
        a, b = int(cap.start * self.fps), int(cap.end * self.fps)
        seg = feats[a:b]
        seg_name = f"{name}@{cap.start:g}-{cap.end:g}"
        if len(seg) < min_frames or (max_frames is not None and len(seg) > max_frames):
            reason = f"caption span {cap.start:g}-{cap.end:g} s has {len(seg)} frames"
            self.rejected.append(
                Rejection(seg_name, str(self.root / TEXTS_DIR / f"{name}.txt"), reason)
            )
            return
        self.items.append(MotionItem(seg, [cap.text], seg_name, family, [cap], shown))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> MotionItem:
        return self.items[i]

    def __iter__(self):
        return iter(self.items)

    def families(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for it in self.items:
            out[it.family or "?"] = out.get(it.family or "?", 0) + 1
        return out
