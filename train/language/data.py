"""Dataset folders for the language trainers, checked before any training starts.

A folder is HumanML3D-layout (``new_joint_vecs/``, ``texts/``, ``Mean.npy``, ``Std.npy``,
``train.txt`` ...) or MotionMillion-layout (``motion_data/vector_272/``, ``texts/``,
``mean_std/vector_272/``, ``split/version1/t2m_60_300/``); a ``rgd data build`` output is
accepted too (its ``humanml3d/`` is used). Structural problems (a missing file, a clip whose
feature size differs from the dataset's, a clip without captions, NaN) stop the run with the
path and the reason; clips that are merely too short are skipped and counted.

``BatchPlan`` makes every global batch a function of (seed, step) alone, so resuming needs
only the step counter and a rank's shard of a batch is the same rows a single process would
have used.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from train.data.heldout import FamilyError, check_exclusion
from train.data.humanml3d import SPLITS, HumanML3DDataset

Format = Literal["humanml3d", "motionmillion"]
FATAL_REASONS = (
    "missing",
    "wrong feature size",
    "unknown format",
    "contains NaN",
    "no captions",
    "captions unreadable",
)
_HML_REQUIRED = ("new_joint_vecs", "texts", "Mean.npy", "Std.npy")
_MM_REQUIRED = (
    "motion_data/vector_272",
    "texts",
    "mean_std/vector_272/mean.npy",
    "mean_std/vector_272/std.npy",
)


class DataError(ValueError):
    """A dataset that can't be trained on; the message starts with the offending path."""


@dataclass
class Clip:
    """One training item: raw features (T, D) float32 and its captions."""

    name: str
    features: np.ndarray
    captions: list[str]
    family: str | None = None
    shown: tuple[str, ...] = ()  # every family the clip shows (heldout.shown_families)


@dataclass
class LanguageData:
    """The splits of one dataset folder, with the dataset's own feature statistics."""

    root: Path
    format: Format
    feature_dim: int
    fps: float
    mean: np.ndarray
    std: np.ndarray
    splits: dict[str, list[Clip]] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)

    def split(self, name: str) -> list[Clip]:
        if name not in self.splits:
            raise DataError(f"{self.root}: no split {name!r} (have {sorted(self.splits)})")
        return self.splits[name]

    def content_hash(self) -> str:
        """sha256 over format, statistics and every clip (name, features, captions)."""
        h = hashlib.sha256(f"{self.format}:{self.feature_dim}".encode())
        h.update(self.mean.tobytes() + self.std.tobytes())
        for s in sorted(self.splits):
            for c in self.splits[s]:
                h.update(f"{s}/{c.name}".encode())
                h.update(np.ascontiguousarray(c.features).tobytes())
                h.update("\n".join(c.captions).encode())
        return h.hexdigest()


def resolve_data_dir(data: str | None, synth_preset: str = "default") -> Path:
    """The folder a run trains on; unset: rgd-synth, built (human side only) if missing."""
    from train.language.config import default_data_dir

    if data is None:
        root = (Path(default_data_dir(synth_preset)) / "humanml3d").resolve()
        if not (root / "all.txt").is_file():
            build_synth(root, synth_preset)
        return root
    p = Path(data).resolve()
    if not p.exists():
        raise DataError(f"{p}: no such dataset folder")
    if (p / "humanml3d").is_dir() and not (p / "new_joint_vecs").is_dir():
        p = p / "humanml3d"
    return p


def build_synth(root: Path, synth_preset: str) -> Path:
    """Write rgd-synth's clips in HumanML3D layout (no G1 retargeting: not needed here)."""
    import train.data.synth  # noqa: F401  (registers the synth presets)
    from rgd.config import preset
    from train.data.synth import build_library

    build_library(root, preset("synth", synth_preset, workers=1))
    return root


def detect_format(root: Path) -> Format:
    """HumanML3D or MotionMillion layout; otherwise say which files are missing."""
    if (root / "motion_data" / "vector_272").is_dir():
        missing = [r for r in _MM_REQUIRED if not (root / r).exists()]
        fmt: Format = "motionmillion"
    else:
        missing = [r for r in _HML_REQUIRED if not (root / r).exists()]
        fmt = "humanml3d"
    if missing:
        raise DataError(
            f"{root / missing[0]}: missing ({fmt} layout needs {', '.join(missing)}; "
            "is this a HumanML3D or MotionMillion folder?)"
        )
    return fmt


def _split_file(root: Path, fmt: Format, split: str) -> Path:
    if fmt == "motionmillion":
        from train.data.motionmillion import SPLIT_DIR

        return root / SPLIT_DIR / f"{split}.txt"
    return root / f"{split}.txt"


def _stats(root: Path, fmt: Format) -> tuple[np.ndarray, np.ndarray]:
    if fmt == "motionmillion":
        from train.data.motionmillion import MEAN_STD_DIR

        base, names = root / MEAN_STD_DIR, ("mean.npy", "std.npy")
    else:
        base, names = root, ("Mean.npy", "Std.npy")
    out = []
    for n in names:
        try:
            a = np.load(base / n, allow_pickle=False)
        except Exception as e:  # noqa: BLE001 -- any unreadable stats file is bad input
            raise DataError(f"{base / n}: unreadable ({type(e).__name__}: {e})") from None
        if a.ndim != 1 or not np.isfinite(a).all():
            raise DataError(f"{base / n}: expected a finite 1-D array, got shape {a.shape}")
        out.append(a.astype(np.float32))
    if out[0].shape != out[1].shape:
        raise DataError(f"{base / names[1]}: shape {out[1].shape} differs from the mean's")
    return out[0], np.maximum(out[1], 1e-6)


def _load_split(root: Path, fmt: Format, split: str, dim: int, min_frames: int):
    if fmt == "motionmillion":
        from train.data.motionmillion import MotionMillionDataset

        return MotionMillionDataset(root, split, min_frames=min_frames)
    return HumanML3DDataset(root, split, min_frames=min_frames, feature_dim=dim)


def load_data(
    root: Path,
    splits: tuple[str, ...] = ("train", "val", "test"),
    min_frames: int | None = None,
    need: tuple[str, ...] = ("train",),
    exclude_families: tuple[str, ...] = (),
) -> LanguageData:
    """Load and validate ``splits`` of ``root`` (those in ``need`` must exist), without the
    clips of ``exclude_families`` in the splits trained or validated on."""
    if not root.is_dir():
        raise DataError(f"{root}: no such dataset folder")
    fmt = detect_format(root)
    mean, std = _stats(root, fmt)
    fps = 30.0 if fmt == "motionmillion" else 20.0
    min_frames = min_frames if min_frames is not None else int(2 * fps)
    out = LanguageData(root, fmt, int(mean.shape[0]), fps, mean, std)
    for split in splits:
        if not _split_file(root, fmt, split).is_file():
            if split in need:
                raise DataError(f"{_split_file(root, fmt, split)}: missing split file")
            continue
        ds = _load_split(root, fmt, split, out.feature_dim, min_frames)
        fatal = [r for r in ds.rejected if r.reason.startswith(FATAL_REASONS)]
        if fatal:
            more = f" (and {len(fatal) - 1} more)" if len(fatal) > 1 else ""
            raise DataError(f"{fatal[0].path}: {fatal[0].reason}{more}")
        out.skipped[split] = len(ds.rejected)
        out.splits[split] = [_clip(it) for it in ds.items]
        if split in need and not out.splits[split]:
            raise DataError(f"{_split_file(root, fmt, split)}: no usable clips")
    if exclude_families:
        _exclude(out, exclude_families)
    return out


TRAINING_SPLITS = ("train", "val")  # the test split keeps the held-out families


def _exclude(data: LanguageData, families: tuple[str, ...]) -> None:
    train = data.splits.get("train", [])
    try:
        check_exclusion(families, (c.family for c in train), f"{data.root} (train)")
    except FamilyError as e:
        raise DataError(str(e)) from None
    held = set(families)  # a clip leaves if it shows one of them (a transition into one too)
    for split in TRAINING_SPLITS:
        if split in data.splits:
            clips = data.splits[split]
            data.splits[split] = [c for c in clips if held.isdisjoint(c.shown or (c.family,))]


def _clip(it) -> Clip:
    caps = [c.strip() for c in it.captions if c.strip()]
    feats = np.ascontiguousarray(it.features, dtype=np.float32)
    return Clip(it.name, feats, caps, it.family, it.shown)


def all_splits() -> tuple[str, ...]:
    return SPLITS


# ---- deterministic batches -----------------------------------------------------------------


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(list(key))


class BatchPlan:
    """Global batch ``step`` (1-based) of ``n`` items: epochs of seeded permutations."""

    def __init__(self, n: int, batch: int, seed: int, stream: int = 0):
        if n <= 0:
            raise ValueError("no items to sample batches from")
        self.n, self.batch, self.seed, self.stream = n, batch, seed, stream
        self._epoch, self._perm = -1, np.arange(n)

    def _perm_of(self, epoch: int) -> np.ndarray:
        if epoch != self._epoch:
            self._epoch, self._perm = epoch, _rng(self.seed, self.stream, epoch).permutation(self.n)
        return self._perm

    def indices(self, step: int) -> np.ndarray:
        pos = np.arange((step - 1) * self.batch, step * self.batch)
        out = np.empty(self.batch, dtype=np.int64)
        for e in np.unique(pos // self.n):
            sel = pos // self.n == e
            out[sel] = self._perm_of(int(e))[pos[sel] % self.n]
        return out

    def rng(self, step: int) -> np.random.Generator:
        """Randomness of batch ``step`` (crops, caption choice), the same on every rank."""
        return _rng(self.seed, self.stream, 1_000_003, step)


def shard(rows: np.ndarray, rank: int, world: int) -> np.ndarray:
    """Rank ``rank``'s contiguous share of a global batch (the batch must divide evenly)."""
    b = len(rows)
    if b % world:
        raise ValueError(f"global batch {b} does not divide over {world} ranks")
    k = b // world
    return rows[rank * k : (rank + 1) * k]


def crop_window(
    length: int, window: int, rng: np.random.Generator, unit: int = 1
) -> tuple[int, int]:
    """A random ``[start, end)`` of at most ``window`` frames; its length is a multiple of
    ``unit`` and its start on a ``unit`` grid."""
    if length <= window:
        return 0, length - length % unit
    start = int(rng.integers(0, (length - window) // unit + 1)) * unit
    return start, start + window
