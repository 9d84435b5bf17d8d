"""Build the rgd-synth library on disk, in HumanML3D layout, resumably, on several cores.

Every clip is made from (seed, family, index) alone, so a build is the same whatever the
worker count or order, and an interrupted one resumes by skipping clips whose files are all
there (each file is renamed into place only once written). Splits are made of whole parameter
groups per family, so the test clips' parameter ranges never appear in training.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import time
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim.human_features import features_to_joints, joints_to_features
from train.data.humanml3d import (
    FeatureStats,
    clip_complete,
    read_meta,
    save_text,
    write_clip,
    write_mean_std,
    write_split,
)
from train.data.synth.config import SynthConfig
from train.data.synth.families import (
    FAMILIES,
    MAX_SECONDS,
    MIN_SECONDS,
    generate,
    generate_mirrored,
    mirror_family,
)
from train.data.synth.quality import assess

VERSION = 1
Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class ClipTask:
    family: str
    index: int
    seed: int
    group: int
    groups: int
    split: str
    mirror: bool
    captions: int
    out: str

    @property
    def name(self) -> str:
        return f"{self.family}_{self.index:05d}"


@dataclass
class BuildReport:
    out_dir: str
    clips: int = 0  # clips in the library (including mirrored ones)
    written: int = 0  # clips made by this run
    skipped: int = 0  # clips found complete and kept (resume)
    seconds: float = 0.0  # wall time of this run
    frames: int = 0
    splits: dict[str, int] = field(default_factory=dict)
    families: dict[str, int] = field(default_factory=dict)
    rejected: list[dict] = field(default_factory=list)
    slide_cm: float = 0.0  # mean foot-joint motion per contact frame, over the library (cm)
    slide_max_cm: float = 0.0
    min_height_m: float = 0.0  # lowest joint of any clip (negative: under the floor)
    max_bone_err_m: float = 0.0
    max_knee_deg: float = 0.0
    max_hyperextension_m: float = 0.0

    def save(self, path: str | Path) -> Path:
        return save_text(path, json.dumps(asdict(self), indent=2, sort_keys=True) + "\n")


def _family_seed(seed: int, family: str) -> int:
    return zlib.crc32(f"{seed}:{family}".encode())


def split_of_groups(seed: int, family: str, groups: int, val: int, test: int) -> dict[int, str]:
    """Which split each parameter group of a family goes to (fixed per seed)."""
    perm = np.random.default_rng(_family_seed(seed, family) + 7).permutation(groups)
    out = {int(g): "train" for g in perm}
    for g in perm[:test]:
        out[int(g)] = "test"
    for g in perm[test : test + val]:
        out[int(g)] = "val"
    return out


def plan(cfg: SynthConfig, out_dir: str | Path) -> list[ClipTask]:
    """Every clip of the library, in a fixed order."""
    tasks = []
    groups = cfg.group_count()
    for fam in cfg.family_names():
        splits = split_of_groups(cfg.seed, fam, groups, cfg.val_groups, cfg.test_groups)
        for i in range(cfg.clips_per_family):
            g = i % groups
            tasks.append(
                ClipTask(
                    fam,
                    i,
                    cfg.seed,
                    g,
                    groups,
                    splits[g],
                    cfg.mirror,
                    cfg.captions_per_clip,
                    str(out_dir),
                )
            )
    return tasks


def _draw(task: ClipTask):
    """Parameters and motion of one clip; redraws (same group) until it lasts 2-10 s."""
    fam = FAMILIES[task.family]
    rng = np.random.default_rng([_family_seed(task.seed, task.family), task.index])
    for _ in range(20):
        u = (task.group + rng.random()) / task.groups
        params = fam.sample(rng, u)
        gen = generate(fam, params, rng, task.captions)
        seconds = (len(gen.joints) - 1) / 20.0
        if MIN_SECONDS <= seconds <= MAX_SECONDS:
            return params, gen
    raise ValueError(f"{task.name}: no parameters gave a clip of {MIN_SECONDS}-{MAX_SECONDS} s")


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return round(float(v), 6)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _write(
    task: ClipTask,
    name: str,
    family: str,
    joints,
    contacts,
    captions,
    params,
    mirrored: bool,
    short: float,
) -> dict:
    feats = joints_to_features(joints, contacts)
    rec = features_to_joints(feats)
    q = assess(rec, feats[:, -4:])
    meta = {
        "family": family,
        "source_family": task.family,
        "params": _jsonable(params),
        "mirrored": mirrored,
        "group": task.group,
        "split": task.split,
        "seed": task.seed,
        "index": task.index,
        "frames": len(feats),
        "duration_s": len(feats) / 20.0,
        "generator": "rgd-synth",
        "version": VERSION,
        "quality": _jsonable(q.as_dict()),
        "ik_shortfall_m": round(short, 5),
    }
    write_clip(task.out, name, feats, captions, meta=meta, joints=rec)
    return meta


def build_clip(task: ClipTask) -> list[dict]:
    """Make (or keep, if complete) one clip and its mirror; returns their metadata, or a
    rejection record."""
    names = [task.name] + (["M" + task.name] if task.mirror else [])
    if all(clip_complete(task.out, n, meta=True) for n in names):
        return [{**read_meta(task.out, n), "_name": n, "_skipped": True} for n in names]
    try:
        params, gen = _draw(task)
        metas = [
            {
                **_write(
                    task,
                    task.name,
                    task.family,
                    gen.joints,
                    gen.contacts,
                    gen.captions,
                    params,
                    False,
                    gen.shortfall,
                ),
                "_name": task.name,
            }
        ]
        if task.mirror:
            mg = generate_mirrored(FAMILIES[task.family], params, gen.captions)
            metas.append(
                {
                    **_write(
                        task,
                        names[1],
                        mirror_family(task.family),
                        mg.joints,
                        mg.contacts,
                        mg.captions,
                        params,
                        True,
                        mg.shortfall,
                    ),
                    "_name": names[1],
                }
            )
        return metas
    except Exception as e:  # noqa: BLE001 — one bad clip is reported, the build goes on
        return [{"_name": task.name, "_rejected": f"{type(e).__name__}: {e}"}]


def _check_config(out: Path, cfg: SynthConfig) -> None:
    """Refuse to mix libraries: a folder holds clips of one config (the worker count aside)."""
    p = out / "synth_config.json"
    if p.is_file():
        old = json.loads(p.read_text())
        if {**old, "workers": 0} != {**json.loads(cfg.model_dump_json()), "workers": 0}:
            raise ValueError(
                f"{out} holds a library built with another config ({p}); "
                "use another folder or delete it"
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        save_text(p, json.dumps(json.loads(cfg.model_dump_json()), indent=2, sort_keys=True) + "\n")


def _run(tasks: list[ClipTask], workers: int):
    if workers <= 1 or len(tasks) < 4:
        yield from map(build_clip, tasks)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers) as pool:
        yield from pool.imap_unordered(build_clip, tasks, chunksize=4)


def build_library(
    out_dir: str | Path, cfg: SynthConfig | None = None, progress: Progress | None = None
) -> BuildReport:
    """Build (or resume) the library in ``out_dir``; returns what was done and its quality."""
    cfg = cfg or SynthConfig()
    out = Path(out_dir)
    _check_config(out, cfg)
    tasks = plan(cfg, out)
    t0 = time.monotonic()
    rep = BuildReport(str(out))
    metas: list[dict] = []
    for k, result in enumerate(_run(tasks, cfg.workers)):
        for m in result:
            if "_rejected" in m:
                rep.rejected.append({"name": m["_name"], "reason": m["_rejected"]})
                continue
            metas.append(m)
            rep.skipped += int(bool(m.get("_skipped")))
            rep.written += int(not m.get("_skipped"))
        if progress is not None:
            progress(k + 1, len(tasks), result[0]["_name"])
    _finish(out, metas, rep)
    rep.seconds = time.monotonic() - t0
    rep.save(out / "synth_report.json")
    return rep


def _finish(out: Path, metas: list[dict], rep: BuildReport) -> None:
    """Splits, Mean/Std (over the training split) and the library's summary numbers."""
    metas.sort(key=lambda m: m["_name"])
    by_split: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    stats = FeatureStats()
    slide_sum = slide_n = 0.0
    for m in metas:
        by_split[m["split"]].append(m["_name"])
        rep.families[m["family"]] = rep.families.get(m["family"], 0) + 1
        rep.frames += m["frames"]
        q = m["quality"]
        slide_sum += q["slide_cm"] * q["contact_frames"]
        slide_n += q["contact_frames"]
        rep.slide_max_cm = max(rep.slide_max_cm, q["slide_max_cm"])
        rep.min_height_m = min(rep.min_height_m, q["min_height_m"])
        rep.max_bone_err_m = max(rep.max_bone_err_m, q["bone_err_m"])
        rep.max_knee_deg = max(rep.max_knee_deg, q["knee_max_deg"])
        rep.max_hyperextension_m = max(rep.max_hyperextension_m, q["hyperextension_m"])
        if m["split"] == "train":
            stats.add(np.load(out / "new_joint_vecs" / f"{m['_name']}.npy"))
    rep.clips = len(metas)
    rep.slide_cm = slide_sum / max(slide_n, 1)
    rep.splits = {k: len(v) for k, v in by_split.items()}
    for k, v in by_split.items():
        write_split(out, k, v)
    write_split(out, "train_val", by_split["train"] + by_split["val"])
    write_split(out, "all", [m["_name"] for m in metas])
    if stats.n:
        write_mean_std(out, *stats.finish())
    save_text(
        out / "metadata.jsonl",
        "".join(
            json.dumps(
                {k: v for k, v in m.items() if not k.startswith("_")} | {"name": m["_name"]},
                sort_keys=True,
            )
            + "\n"
            for m in metas
        ),
    )
