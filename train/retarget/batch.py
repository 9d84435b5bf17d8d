"""Batch retargeting of a HumanML3D-format folder: every clip is loaded (bad input rejected
with its file and reason), retargeted, judged by the stability filter and recorded.

Per clip ``NAME`` in ``OUT``: ``g1/NAME.npz`` (kept motions; those the filter drops go to
``g1/dropped/``) and ``g1/status/NAME.json`` (kept, or why not). The status record is written
atomically after the motion file, so a clip counts as done only when both are in place; an
interrupted run resumes with the clips that are not.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from train.data.heldout import shown_families
from train.retarget.config import ProcessConfig

Progress = Callable[[str, int, int], None]  # (stage, done, total)
G1_DIR, STATUS_DIR, DROPPED_DIR = "g1", "status", "dropped"
HML_DIR = "humanml3d"  # rgd data build's human clips, beside g1/
SPLITS = ("train", "val", "test")


# --------------------------------------------------------------------------- one clip


@dataclass(frozen=True)
class ClipJob:
    name: str
    hml_root: str
    out_root: str
    cfg_json: str  # ProcessConfig, as JSON (cheap to send to a worker)


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def status_path(out_root: str | Path, name: str) -> Path:
    return Path(out_root) / G1_DIR / STATUS_DIR / f"{name}.json"


def clip_done(out_root: str | Path, name: str) -> bool:
    """Finished earlier: its status is recorded (and, if kept, its motion file exists)."""
    p = status_path(out_root, name)
    if not p.is_file():
        return False
    try:
        st = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    return not st.get("kept") or (Path(out_root) / G1_DIR / f"{name}.npz").is_file()


def load_human(hml_root: Path, name: str, min_frames: int):
    """(joints (T,22,3), captions, meta) of one clip, or a rejection reason naming the file."""
    import numpy as np

    from sim.human_features import FEATURE_DIM, features_to_joints
    from train.data.humanml3d import FEATS_DIR, JOINTS_DIR, TEXTS_DIR, load_features, read_meta
    from train.data.humanml3d import read_texts as read_caps

    fpath = hml_root / FEATS_DIR / f"{name}.npy"
    feats, why = load_features(fpath, FEATURE_DIM, min_frames, None)
    if feats is None:
        return None, f"{fpath}: {why}"
    jpath = hml_root / JOINTS_DIR / f"{name}.npy"
    joints = None
    if jpath.is_file():
        try:
            joints = np.load(jpath, allow_pickle=False)
        except Exception as e:  # noqa: BLE001 -- an unreadable file is a rejection
            return None, f"{jpath}: unknown format: not a readable .npy file ({e})"
        if joints.shape[1:] != (22, 3) or not np.isfinite(joints).all():
            return None, f"{jpath}: joints of shape {joints.shape} or not finite"
    if joints is None:
        joints = features_to_joints(feats)
    tpath = hml_root / TEXTS_DIR / f"{name}.txt"
    try:
        caps = [c.text for c in read_caps(tpath)] if tpath.is_file() else []
    except (OSError, UnicodeDecodeError, ValueError) as e:
        return None, f"{tpath}: captions unreadable ({e})"
    return (joints.astype(np.float64), caps, read_meta(hml_root, name)), None


def process_clip(job: ClipJob) -> dict:
    """Load, retarget, filter and write one clip; returns (and records) its status."""
    from sim.g1_motion import MotionFileError
    from sim.retarget.api import retarget
    from sim.retarget.human import HumanMotionError
    from train.retarget.metrics import foot_sliding
    from train.retarget.stability import check_stability

    cfg = ProcessConfig.model_validate_json(job.cfg_json)
    out = Path(job.out_root)
    st: dict[str, Any] = {"name": job.name, "kept": False, "stage": "input", "reason": ""}
    loaded, why = load_human(Path(job.hml_root), job.name, cfg.min_frames)
    if loaded is None:
        st["reason"] = why
        _write_json(status_path(out, job.name), st)
        return st
    joints, caps, meta = loaded
    st.update(family=meta.get("family"), captions=caps, source_frames=len(joints))
    try:
        m = retarget(joints, 20.0, cfg.setting, cfg.retarget, name=job.name, captions=caps)
    except (HumanMotionError, MotionFileError, ValueError) as e:
        st.update(stage="retarget", reason=f"{job.name}: retargeting failed ({e})")
        _write_json(status_path(out, job.name), st)
        return st
    rep = check_stability(m, cfg.stability)
    m.meta.update(source={"dataset": job.hml_root, "clip": job.name}, family=meta.get("family"),
                  shown=list(shown_families(meta)), stability=rep.summary())  # fmt: skip
    st.update(
        stage="stability", kept=rep.kept, reason=rep.reason, frames=m.num_frames,
        duration_s=m.duration_s, keybody_err_mean=m.meta["keybody_err_mean"],
        foot_sliding_cm=foot_sliding(m), retarget_s=m.meta["retarget_s"],
    )  # fmt: skip
    # dropped motions are kept aside, to inspect or re-filter without retargeting again
    m.save(out / G1_DIR / ("" if rep.kept else DROPPED_DIR) / f"{job.name}.npz")
    _write_json(status_path(out, job.name), st)
    return st


def _init_worker() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def _pool_map(jobs: list[ClipJob], workers: int):
    if workers <= 1 or len(jobs) <= 1:
        yield from map(process_clip, jobs)
        return
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    pool = ctx.Pool(min(workers, len(jobs)), initializer=_init_worker)
    try:
        yield from pool.imap_unordered(process_clip, jobs, chunksize=2)
        pool.close()
    finally:
        pool.terminate()
        pool.join()


# --------------------------------------------------------------------------- a whole folder


def list_clips(hml_root: Path) -> list[str]:
    """Clip names of a HumanML3D folder: ``all.txt``, else its split files, else every
    feature file."""

    def read(p: Path) -> list[str]:
        return [x.strip() for x in p.read_text().splitlines() if x.strip()] if p.is_file() else []

    names = read(hml_root / "all.txt")
    if not names:
        names = [n for s in SPLITS for n in read(hml_root / f"{s}.txt")]
    if not names:
        names = [p.stem for p in (hml_root / "new_joint_vecs").glob("*")]
    return sorted(dict.fromkeys(names))


def process_folder(
    hml_root: str | Path, out_root: str | Path, cfg: ProcessConfig, progress: Progress | None = None
) -> dict:
    """Retarget and filter every clip not done yet; returns counts of this run."""
    hml, out = Path(hml_root), Path(out_root)
    names = list_clips(hml)[: cfg.max_clips]
    todo = [n for n in names if not clip_done(out, n)]
    jobs = [ClipJob(n, str(hml), str(out), cfg.model_dump_json()) for n in todo]
    skipped = len(names) - len(todo)
    t0 = time.perf_counter()
    if progress:
        progress("retarget", skipped, len(names))
    for i, _st in enumerate(_pool_map(jobs, cfg.workers), start=1):
        if progress:
            progress("retarget", skipped + i, len(names))
    write_g1_splits(hml, out, names)
    return {"clips": len(names), "processed": len(todo), "resumed_skipped": skipped,
            "seconds": time.perf_counter() - t0}  # fmt: skip


def write_g1_splits(hml: Path, out: Path, names: list[str]) -> None:
    kept = {n for n in names if (out / G1_DIR / f"{n}.npz").is_file()}
    for s in SPLITS:
        p = hml / f"{s}.txt"
        if p.is_file():
            sel = [x.strip() for x in p.read_text().splitlines() if x.strip() in kept]
            (out / G1_DIR).mkdir(parents=True, exist_ok=True)
            (out / G1_DIR / f"{s}.txt").write_text("".join(f"{n}\n" for n in sel))


def read_statuses(out_root: str | Path, names: list[str]) -> list[dict]:
    out = []
    for n in names:
        p = status_path(out_root, n)
        if p.is_file():
            out.append(json.loads(p.read_text()))
    return out
