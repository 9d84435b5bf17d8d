"""Clips for the retargeting benchmarks: a HumanML3D-format folder (e.g. a ``rgd data build``
output's ``humanml3d/``), or else a small rgd-synth library built in a temporary folder (one
clip per family), plus the real HumanML3D example when ``../shared`` is present."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO.parent / "shared" / "data" / "humanml3d_example" / "new_joints" / "012314.npy"


def _from_folder(hml: Path, n: int, seed: int) -> list[tuple[str, str, np.ndarray]]:
    from train.data.humanml3d import read_meta
    from train.retarget.batch import list_clips

    names = list_clips(hml)
    rng = np.random.default_rng(seed)
    pick = sorted(rng.choice(len(names), size=min(n, len(names)), replace=False))
    out = []
    for i in pick:
        p = hml / "new_joints" / f"{names[i]}.npy"
        if p.is_file():
            fam = read_meta(hml, names[i]).get("family") or "?"
            out.append((names[i], fam, np.load(p).astype(np.float64)))
    return out


def load_clips(data: str | None, n: int, seed: int = 0) -> list[tuple[str, str, np.ndarray]]:
    """Up to ``n`` (name, family, joints (T,22,3) at 20 fps) clips, chosen at random."""
    if data:
        clips = _from_folder(Path(data), n, seed)
    else:
        from train.data.synth import SynthConfig, build_library

        tmp = Path(tempfile.mkdtemp(prefix="rgd-bench-"))
        build_library(tmp, SynthConfig(clips_per_family=1, mirror=False, workers=1))
        clips = _from_folder(tmp, n, seed)
    if EXAMPLE.is_file():
        clips.append(("humanml3d_012314", "humanml3d", np.load(EXAMPLE).astype(np.float64)))
    return clips
