"""``rgd data build`` / ``rgd data import``: a HumanML3D-format folder -> G1 reference motions.

Layout of an output folder ``OUT``::

    OUT/humanml3d/        the human side, HumanML3D format (built rgd-synth, or an import)
    OUT/g1/NAME.npz       retargeted G1 motions that passed the stability filter
    OUT/g1/{train,val,test}.txt   the kept clips of each split
    OUT/g1/status/NAME.json       one record per processed clip: kept, or why not
    OUT/g1/dropped/NAME.npz       motions the stability filter dropped (for inspection)
    OUT/config.json       the resolved config of the run
    OUT/CARD.md, card.json        the dataset card

A clip's status record is written (atomically) after its motion file, so a clip counts as
done only when both are in place; an interrupted build resumes with the clips that are not.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from rgd.config import RgdConfig, register_preset
from train.retarget.batch import (
    DROPPED_DIR,
    G1_DIR,
    HML_DIR,
    STATUS_DIR,
    Progress,
    list_clips,
    process_folder,
    read_statuses,
)
from train.retarget.config import ProcessConfig


class DataBuildConfig(RgdConfig):
    """``rgd data build``: generate rgd-synth, retarget it to the G1, filter, write a card."""

    out: str = Field("data/rgd", description="Output folder.")
    synth_preset: str = Field("default", description="rgd-synth preset (quick or default).")
    seed: int | None = Field(None, ge=0, description="rgd-synth seed (default: the preset's).")
    families: tuple[str, ...] = Field((), description="rgd-synth families (default: all).")
    clips_per_family: int | None = Field(
        None, ge=1, description="rgd-synth clips per family (default: the preset's)."
    )
    process: ProcessConfig = Field(default_factory=ProcessConfig, description="Per clip.")


class DataImportConfig(RgdConfig):
    """``rgd data import``: convert a user's motion data, retarget and filter it."""

    kind: Literal["humanml3d", "motionmillion", "bvh"] = Field(..., description="Source format.")
    source: str = Field(..., description="The user's dataset folder (or BVH folder).")
    out: str = Field(..., description="Output folder.")
    labels: str | None = Field(None, description="bvh: captions file (CSV file,caption or JSON).")
    mapping: str | None = Field(None, description="bvh: joint-name mapping file (JSON).")
    process: ProcessConfig = Field(default_factory=ProcessConfig, description="Per clip.")


@register_preset("data", "quick")
def _quick() -> DataBuildConfig:
    return DataBuildConfig(out="data/rgd-quick", synth_preset="quick")


@register_preset("data", "default")
def _default() -> DataBuildConfig:
    return DataBuildConfig(out="data/rgd", synth_preset="default")


def _file_digest(p: Path) -> bytes:
    """Bytes of a file, but of a G1 motion its arrays and description: zip entries carry
    write times and the meta the retargeting time, neither of which is content."""
    if p.suffix != ".npz":
        return hashlib.sha256(p.read_bytes()).digest()
    import numpy as np

    h = hashlib.sha256()
    with np.load(p, allow_pickle=False) as z:
        for k in sorted(z.files):
            if k == "info":
                info = json.loads(str(z[k]))
                info.get("meta", {}).pop("retarget_s", None)
                h.update(json.dumps(info, sort_keys=True).encode())
            else:
                h.update(k.encode() + np.ascontiguousarray(z[k]).tobytes())
    return h.digest()


def content_hash(out_root: str | Path, hml_root: str | Path | None = None) -> str:
    """sha256 over the human clips and the kept G1 motions (relative names and contents);
    independent of when or how often the build ran."""
    root = Path(out_root)
    hml = Path(hml_root) if hml_root else root / HML_DIR
    h = hashlib.sha256()
    for base, tag in ((hml, HML_DIR), (root / G1_DIR, G1_DIR)):
        for p in sorted(base.rglob("*")):
            rel = p.relative_to(base)
            skip = {STATUS_DIR, DROPPED_DIR} & set(rel.parts)
            if not p.is_file() or p.name.startswith(".") or skip:
                continue
            h.update(f"{tag}/{rel.as_posix()}".encode())
            h.update(_file_digest(p))
    return h.hexdigest()


def run_data_process(
    hml_root: str | Path,
    out_root: str | Path,
    cfg: ProcessConfig,
    source: dict,
    progress: Progress | None = None,
) -> dict:
    """Retarget + filter a HumanML3D folder into ``out_root`` and write the dataset card."""
    run = process_folder(hml_root, out_root, cfg, progress)
    names = list_clips(Path(hml_root))[: cfg.max_clips]
    statuses = read_statuses(out_root, names)
    digest = content_hash(out_root, hml_root)
    return write_card(out_root, card_data(statuses, source, run, digest, str(hml_root)))


def _stage(progress: Progress | None, stage: str):
    """Adapt ``(stage, done, total)`` to the libraries' ``(done, total, item)`` callbacks."""
    return None if progress is None else (lambda done, total, _item: progress(stage, done, total))


def synth_config(cfg: DataBuildConfig):
    """The rgd-synth config of a build: its preset, with the build's seed and workers."""
    import train.data.synth  # noqa: F401 -- registers the synth presets
    from rgd.config import preset

    over: dict[str, Any] = {"workers": cfg.process.workers}
    for k in ("seed", "clips_per_family"):
        if getattr(cfg, k) is not None:
            over[k] = getattr(cfg, k)
    if cfg.families:
        over["families"] = cfg.families
    return preset("synth", cfg.synth_preset, **over)


def run_data_build(cfg: DataBuildConfig, progress: Progress | None = None) -> dict:
    """Build rgd-synth, retarget every clip, filter, write the card; resumable."""
    from train.data.synth import build_library

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    synth = synth_config(cfg)
    cfg.save(out / "config.json")
    t0 = time.perf_counter()
    lib = build_library(out / HML_DIR, synth, progress=_stage(progress, "rgd-synth"))
    source = {
        "kind": "rgd-synth", "preset": cfg.synth_preset, "synth": synth.model_dump(),
        "library": _jsonable(lib), "synth_seconds": round(time.perf_counter() - t0, 2),
    }  # fmt: skip
    return run_data_process(out / HML_DIR, out, cfg.process, source, progress)


def run_data_import(cfg: DataImportConfig, progress: Progress | None = None) -> dict:
    """Convert a user's HumanML3D / MotionMillion / BVH data, retarget, filter, card."""
    src, out = Path(cfg.source), Path(cfg.out)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such file or folder")
    out.mkdir(parents=True, exist_ok=True)
    cfg.save(out / "config.json")
    source: dict[str, Any] = {"kind": cfg.kind, "path": str(src.resolve())}
    if cfg.kind == "humanml3d":
        hml = src
    elif cfg.kind == "motionmillion":
        from train.data.motionmillion import convert_to_humanml3d

        hml = out / HML_DIR
        rep = convert_to_humanml3d(src, hml, progress=_stage(progress, "convert"))
        source["convert"] = _jsonable(rep)
    else:
        from train.data.bvh import import_bvh_dir

        hml = out / HML_DIR
        rep = import_bvh_dir(src, hml, labels=cfg.labels, mapping=cfg.mapping,
                             progress=_stage(progress, "bvh"))  # fmt: skip
        source["convert"] = _jsonable(rep)
    return run_data_process(hml, out, cfg.process, source, progress)


def _jsonable(obj: Any) -> Any:
    """A report object (dataclass, pydantic model, dict) as plain JSON data."""
    if obj is None or isinstance(obj, str | int | float | bool):
        return obj
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    if hasattr(obj, "__dataclass_fields__"):
        from dataclasses import asdict

        return _jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set):
        return [_jsonable(v) for v in obj]
    return str(obj)


# --------------------------------------------------------------------------- dataset card


def _stats(xs: list[float]) -> dict:
    if not xs:
        return {"n": 0}
    return {"n": len(xs), "total": round(sum(xs), 3), "min": round(min(xs), 3),
            "mean": round(sum(xs) / len(xs), 3), "max": round(max(xs), 3)}  # fmt: skip


def text_stats(captions: list[str]) -> dict:
    """Counts that say how rich the annotations are."""
    words = [w.strip(".,!?;:").lower() for c in captions for w in c.split()]
    lens = [len(c.split()) for c in captions]
    top = Counter(w for w in words if w)
    return {
        "captions": len(captions),
        "unique_captions": len(set(captions)),
        "words_per_caption": _stats([float(x) for x in lens]),
        "vocabulary": len(top),
        "top_words": dict(top.most_common(20)),
    }


def upstream_rejections(source: dict) -> dict[str, str]:
    """Clips the converter (BVH, MotionMillion) or the rgd-synth build left out, and why."""
    out = {}
    for part in ("convert", "library"):
        for r in (source.get(part) or {}).get("rejected", []) or []:
            if isinstance(r, dict):
                name = r.get("name") or Path(str(r.get("file") or r.get("path"))).stem
                where = r.get("path") or r.get("file") or name
                out[name] = f"[{part}] {where}: {r.get('reason', '?')}"
            else:
                out[str(r)] = f"[{part}] {r}"
    return out


def card_data(statuses: list[dict], source: dict, run: dict, digest: str, hml: str) -> dict:
    """Everything the card reports, as JSON data."""
    kept = [s for s in statuses if s.get("kept")]
    upstream = upstream_rejections(source)
    by_stage = Counter(s["stage"] for s in statuses if not s.get("kept"))
    fam_all = Counter(s.get("family") or "?" for s in statuses)
    fam_kept = Counter(s.get("family") or "?" for s in kept)
    fam_dur = Counter()
    for s in kept:
        fam_dur[s.get("family") or "?"] += s.get("duration_s", 0.0)
    stab = Counter(s["reason"].split(":")[0] for s in statuses if s["stage"] == "stability"
                   and not s.get("kept"))  # fmt: skip
    return {
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "source": source,
        "humanml3d_dir": hml,
        "content_sha256": digest,
        "counts": {
            "clips": len(statuses) + len(upstream),
            "kept": len(kept),
            "rejected_convert": len(upstream),
            "rejected_input": by_stage.get("input", 0),
            "retarget_failed": by_stage.get("retarget", 0),
            "dropped_unstable": by_stage.get("stability", 0),
            "dropped_unstable_by_reason": dict(sorted(stab.items())),
        },  # fmt: skip
        "families": {
            f: {
                "clips": fam_all[f],
                "kept": fam_kept.get(f, 0),
                "kept_duration_s": round(fam_dur.get(f, 0.0), 2),
            }
            for f in sorted(fam_all)
        },  # fmt: skip
        "durations_s": _stats([s["duration_s"] for s in kept]),
        "text": text_stats([c for s in kept for c in s.get("captions", [])]),
        "retarget_quality": {
            "keybody_err_mean_m": _stats([s["keybody_err_mean"] for s in kept]),
            "foot_sliding_cm_per_contact_frame": _stats([s["foot_sliding_cm"] for s in kept]),
            "retarget_s": _stats([s["retarget_s"] for s in kept]),
        },
        "not_kept": upstream
        | {s["name"]: f"[{s['stage']}] {s['reason']}" for s in statuses if not s.get("kept")},
        "run": run,
    }


def card_markdown(c: dict) -> str:
    n, d, t = c["counts"], c["durations_s"], c["text"]
    src = c["source"]
    lines = [
        "# Dataset card", "",
        f"- source: {src.get('kind')} ({src.get('preset') or src.get('path', '')})",
        f"- human motions (HumanML3D format): `{c['humanml3d_dir']}`",
        "- G1 reference motions: `g1/` (50 Hz npz, `sim.g1_motion.G1Motion`)",
        f"- content sha256: `{c['content_sha256']}`",
        f"- created: {c['created']}", "",
        "## Counts", "",
        f"{n['clips']} clips: **{n['kept']} kept**, {n['rejected_convert']} rejected when "
        f"converting, {n['rejected_input']} rejected as input, "
        f"{n['retarget_failed']} failed to retarget, {n['dropped_unstable']} dropped by the "
        f"stability filter {n['dropped_unstable_by_reason'] or ''}.", "",
        f"Kept duration: {d.get('total', 0) / 3600:.2f} h, per clip {d.get('min', 0)}-"
        f"{d.get('max', 0)} s (mean {d.get('mean', 0)} s).", "",
        "## Families", "", "| family | clips | kept | kept duration (s) |", "|---|---|---|---|",
    ]  # fmt: skip
    for f, v in c["families"].items():
        lines.append(f"| {f} | {v['clips']} | {v['kept']} | {v['kept_duration_s']} |")
    w = t["words_per_caption"]
    q = c["retarget_quality"]
    lines += [
        "", "## Text", "",
        f"{t['captions']} captions ({t['unique_captions']} distinct), {w.get('mean', 0)} words "
        f"on average ({w.get('min', 0)}-{w.get('max', 0)}), vocabulary {t['vocabulary']} words.",
        "", "## Retargeting", "",
        f"Key-body error after scaling, mean per clip: {q['keybody_err_mean_m'].get('mean')} m; "
        f"foot sliding {q['foot_sliding_cm_per_contact_frame'].get('mean')} cm per contact frame.",
        "", "## Not kept", "",
    ]  # fmt: skip
    items = list(c["not_kept"].items())
    lines += [f"- `{k}`: {v}" for k, v in items[:200]]
    if len(items) > 200:
        lines.append(f"- ... and {len(items) - 200} more (see card.json)")
    return "\n".join(lines) + "\n"


def write_card(out_root: str | Path, card: dict) -> dict:
    out = Path(out_root)
    (out / "card.json").write_text(json.dumps(card, indent=1, sort_keys=True) + "\n")
    (out / "CARD.md").write_text(card_markdown(card))
    return card


# --------------------------------------------------------------------------- show


class DataShowConfig(RgdConfig):
    """``rgd data show``: the human clip and its G1 retargeting side by side, as an MP4."""

    clip: str = Field(..., description="A G1 motion (.npz), human joints or features (.npy), "
                      "or a clip name inside --data.")  # fmt: skip
    out: str = Field("clip.mp4", description="Video file to write.")
    data: str | None = Field(None, description="A built/imported dataset folder.")
    human: str | None = Field(None, description="Human joints/features (.npy) to show with it.")
    setting: Literal["fast", "phc"] = Field("fast", description="Retarget with (if needed).")
    fps: float = Field(25.0, gt=1.0, le=60.0, description="Video frame rate [Hz].")
    width: int = Field(960, ge=64, le=3840, description="Video width [px].")
    height: int = Field(544, ge=64, le=2160, description="Video height [px].")


def load_human_array(path: str | Path):
    """(T,22,3) joints from a joints or a 263-feature ``.npy`` (HumanML3D, 20 fps)."""
    import numpy as np

    from sim.human_features import FEATURE_DIM, features_to_joints

    a = np.load(path, allow_pickle=False)
    if a.ndim == 3 and a.shape[1:] == (22, 3):
        return a.astype(np.float64)
    if a.ndim == 2 and a.shape[1] == FEATURE_DIM:
        return features_to_joints(a).astype(np.float64)
    raise ValueError(f"{path}: unknown format: shape {a.shape}, expected (T,22,3) or (T,263)")


def _human_for(m, npz: Path, data: Path | None) -> Path | None:
    """The human clip a saved G1 motion came from, if it can still be found."""
    name = m.meta.get("source", {}).get("clip", m.name or npz.stem)
    roots = [npz.parent.parent / HML_DIR, npz.parent.parent.parent / HML_DIR]
    if data:
        roots.insert(0, data / HML_DIR)
    if m.meta.get("source", {}).get("dataset"):
        roots.append(Path(m.meta["source"]["dataset"]))
    for r in roots:
        for sub in ("new_joints", "new_joint_vecs"):
            if (r / sub / f"{name}.npy").is_file():
                return r / sub / f"{name}.npy"
    return None


def resolve_show(cfg: DataShowConfig):
    """(G1 motion, human joints or None) for the clip ``cfg.clip`` names."""
    from sim.g1_motion import G1Motion
    from sim.retarget.api import retarget

    data = Path(cfg.data) if cfg.data else None
    p = Path(cfg.clip)
    if not p.is_file() and data is not None:
        g1, hml = data / G1_DIR, data / HML_DIR
        cands = (g1 / f"{cfg.clip}.npz", g1 / DROPPED_DIR / f"{cfg.clip}.npz",
                 hml / "new_joints" / f"{cfg.clip}.npy")  # fmt: skip
        for cand in cands:
            if cand.is_file():
                p = cand
                break
    if not p.is_file():
        raise FileNotFoundError(f"{cfg.clip}: no such clip file or clip name in --data")
    if p.suffix == ".npz":
        m = G1Motion.load(p)
        hp = Path(cfg.human) if cfg.human else _human_for(m, p, data)
        return m, (load_human_array(hp) if hp else None)
    if p.suffix != ".npy":
        raise ValueError(f"{p}: unknown format (expected .npz or .npy)")
    joints = load_human_array(p)
    return retarget(joints, 20.0, cfg.setting, name=p.stem), joints


def run_data_show(cfg: DataShowConfig) -> Path:
    """Render the clip; returns the video path."""
    from train.retarget.viz import render_side_by_side

    m, joints = resolve_show(cfg)
    return render_side_by_side(m, joints, cfg.out, fps=cfg.fps, width=cfg.width, height=cfg.height)
