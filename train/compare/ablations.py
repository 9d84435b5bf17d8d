"""``rgd eval ablations``: the paper's ablations on this machine.

* Student (Table 4 left): the diffusion student vs the MLP student on the same clips, each
  with latents generated from the clip's caption by its artifact's generator, in-process
  (``train.eval_tracking``).
* Generalization (Table 4 right): the same records split into seen families and
  ``heldout_families``. It means "families the models never saw" only when the artifact's
  autoencoder, generator, teacher and student were trained with ``--exclude-families``
  covering them; the manifest records each part's exclusion and the table says which parts
  saw the held-out families.
* DDIM steps: per step count, the student's tick latency (one thread, p50/p99 over
  ``latency_iters`` calls) and its tracking success / E_mpkpe; a PNG curve.
* Causal adaptive sampling (Table 6): two teacher runs (``rgd train teacher``), identical but
  for ``env.cas.enabled``, evaluated on the held-out split.
* Experts (1, 3, 5, 7): teacher runs with ``net.num_experts`` set (CAS on; 5 is the CAS run).
* The generator's diffusion head, MLP vs DiT (Table 5), with ``head``: two generator
  trainings identical but for the head, one evaluator (``train.compare.head``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from train.compare.common import (
    commit,
    finish_report,
    fmt,
    machine,
    md_table,
    quick_artifact,
    quick_data,
)
from train.compare.config import EvalAblationsConfig
from train.compare.head import head_comparison, head_markdown
from train.compare.seeds import (
    METRICS,
    family_shares,
    kind_difference,
    mean_over,
    merged_clips,
    over_seeds,
)

ABLATION_FAMILIES = ("squat", "wave_right", "spin")  # quick data: spin is a held-out family
HEAD_NOT_RUN = "not run: compute (two generator trainings; pass --head)"


def _track(
    art,
    data: str,
    cfg: EvalAblationsConfig,
    steps: int | None = None,
    split: str | None = None,
    families: tuple[str, ...] = (),
) -> dict:
    """``rgd eval tracking`` in-process (latents generated from the captions), optionally
    with another DDIM step count, or on another split and only some families (then every
    clip of theirs); the aggregate with per-clip rows."""
    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.inprocess import run_inprocess
    from train.eval_tracking.report import aggregate
    from train.metrics.tracking import record_metrics
    from train.student.latents import tracked_clips

    split, clips = (split, None) if split else (cfg.split, cfg.clips)
    tc = EvalTrackingConfig(artifacts=str(art.path), data=data, split=split, families=families,
                            clips=clips, seed=cfg.seed, start=cfg.start)  # fmt: skip
    lib, motions = tracked_clips(data, split, clips, families)
    records = run_inprocess(art, lib, motions, tc, data, steps=steps)
    clips = [record_metrics(lib.names[c], records[c]) for c in range(lib.num_clips)]
    return aggregate(clips, lib.families)


def split_families(res: dict, heldout: tuple[str, ...], heldout_res: dict | None = None) -> dict:
    """Success and errors over the seen and the held-out families' clips (those of
    ``heldout_res`` where the held-out families were tracked on a split of their own)."""
    out = {}
    for name, sel in (("seen", lambda f: f not in heldout), ("heldout", lambda f: f in heldout)):
        src = heldout_res if name == "heldout" and heldout_res is not None else res
        rows = [r for r in src["per_clip"] if sel(r["family"])]
        out[name] = {
            "clips": len(rows),
            "families": sorted({r["family"] for r in rows}),
            "success": (sum(bool(r["success"]) for r in rows) / len(rows)) if rows else None,
            "e_mpjpe": mean_over(rows, "e_mpjpe"),
            "e_mpkpe": mean_over(rows, "e_mpkpe"),
        }
    return out


TRAINED_PARTS = ("autoencoder", "generator", "teacher", "student")


def parts_that_saw(manifest, heldout: tuple[str, ...]) -> list[str]:
    """The parts of an artifact trained with (some of) the held-out families, from the
    exclusions its manifest records (a part with no record saw everything)."""
    held = manifest.training_config.get("excluded_families") or {}
    return [p for p in TRAINED_PARTS if not set(heldout) <= set(held.get(p, []))]


def student_latency(art, steps: int, iters: int) -> dict:
    """Tick latency of the student at ``steps`` DDIM steps [ms], one thread."""
    rng = np.random.default_rng(0)
    h = rng.normal(0, 0.3, art.manifest.history_dim).astype(np.float32)
    c = rng.normal(0, 1, art.manifest.student.condition_dim).astype(np.float32)
    n = np.zeros(art.manifest.action_dim, np.float32)
    for _ in range(20):
        art.student.act_steps(h, c, n, steps)
    ts = np.empty(iters)
    for i in range(iters):
        t0 = time.perf_counter()
        art.student.act_steps(h, c, n, steps)
        ts[i] = time.perf_counter() - t0
    ms = ts * 1e3
    return {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
            "mean": float(ms.mean()), "n": iters}  # fmt: skip


def ddim_curve(art, data: str, cfg: EvalAblationsConfig, echo) -> list[dict]:
    have = set(art.student.table_steps)
    rows = []
    for k in cfg.ddim_steps:
        if k not in have:
            rows.append({"steps": k, "not_run": f"no table for {k} steps in the artifact"})
            continue
        echo(f"DDIM {k} steps: latency and tracking ...")
        res = _track(art, data, cfg, steps=k)
        rows.append({"steps": k, "latency_ms": student_latency(art, k, cfg.latency_iters),
                     "success": res["success"], "e_mpjpe": res["e_mpjpe"],
                     "e_mpkpe": res["e_mpkpe"], "action_jerk": res["action_jerk"],
                     "clips": res["clips"]})  # fmt: skip
    return rows


def plot_ddim(rows: list[dict], out: str | Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ran = [r for r in rows if "latency_ms" in r]
    k = [r["steps"] for r in ran]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(k, [r["latency_ms"]["p50"] for r in ran], "o-", label="tick latency p50")
    ax.plot(k, [r["latency_ms"]["p99"] for r in ran], "s--", label="tick latency p99")
    ax.set(xlabel="DDIM steps", ylabel="student inference per tick [ms]", title=title)
    ax.set_xscale("log")
    ax.set_xticks(k, [str(x) for x in k])
    ax2 = ax.twinx()
    ax2.plot(k, [r["success"] for r in ran], "^-", color="tab:green", label="success")
    ax2.plot(k, [r["e_mpkpe"] for r in ran], "v:", color="tab:red", label="E_mpkpe [m]")
    ax2.set(ylabel="success / E_mpkpe [m]", ylim=(0, max(1.0, *[r["e_mpkpe"] for r in ran])))
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    fig.tight_layout()
    p = Path(out)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def teacher_run(data: str, out: Path, cfg: EvalAblationsConfig, cas: bool, experts: int) -> dict:
    """One teacher training (``rgd train teacher``), its last held-out evaluation."""
    import train.teacher.config  # noqa: F401  (registers the presets)
    from rgd.config import preset
    from train.teacher.runner import run_train_teacher

    base = preset("train.teacher", cfg.teacher_preset, data=data, out=str(out), seed=cfg.seed)
    d = base.model_dump()
    d["env"]["cas"]["enabled"] = cas
    d["net"]["num_experts"] = experts
    if cfg.teacher_iters:
        d.update(stage1_iters=cfg.teacher_iters, stage2_iters=0, eval_every=cfg.teacher_iters)
    tcfg = type(base).model_validate(d)
    t0 = time.monotonic()
    res = run_train_teacher(tcfg)
    last = res["last"]
    ev = {k[len("eval/") :]: v for k, v in last.items() if k.startswith("eval/")}
    return {
        "cas": cas, "experts": experts, "iterations": res["iteration"], "status": res["status"],
        "success": ev.get("success"), "e_mpjpe": ev.get("e_mpjpe"), "e_mpkpe": ev.get("e_mpkpe"),
        "eval_clips": ev.get("clips"), "wall_s": round(time.monotonic() - t0, 1),
        "env_steps": res["iteration"] * tcfg.env.num_envs * tcfg.ppo.steps_per_env,
        "run_dir": res["run_dir"],
    }  # fmt: skip


def run_eval_ablations(cfg: EvalAblationsConfig, echo=lambda m: None) -> dict:
    t_start = time.monotonic()
    tmp = None if cfg.work_dir else tempfile.TemporaryDirectory(prefix="rgd-ablations-")
    work = Path(cfg.work_dir or tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    try:
        return _run(cfg, work, echo, t_start)
    finally:
        if tmp is not None:
            tmp.cleanup()


def heldout_present(data: str, cfg: EvalAblationsConfig) -> tuple[str, ...] | None:
    """The held-out families to track on ``heldout_split`` (those the data has clips of: an
    absent one counts 0, as on ``split``), or None where they are counted on ``split``."""
    if not cfg.heldout_split or cfg.heldout_split == cfg.split or not cfg.heldout_families:
        return None
    from train.envs.motion_lib import motion_family, select_motions

    present = {motion_family(m) for _, m in select_motions(data, cfg.heldout_split)}
    return tuple(f for f in cfg.heldout_families if f in present)


def _heldout(art, data: str, cfg: EvalAblationsConfig, fams: tuple[str, ...] | None, echo):
    """The held-out families ``fams`` tracked on ``heldout_split`` (every clip of theirs)."""
    if fams is None:
        return None
    if not fams:
        return {"per_clip": []}
    echo(f"  held-out families {', '.join(fams)} on split {cfg.heldout_split!r} ...")
    return _track(art, data, cfg, split=cfg.heldout_split, families=fams)


def _student_seed(art, path: str, kind: str, data: str, cfg: EvalAblationsConfig,
                  heldout_fams, echo) -> dict:  # fmt: skip
    """One artifact (one training seed) of ``kind``: tracking, and its seen/held-out split."""
    st = art.manifest.training_config.get("student")
    seed = st.get("seed") if isinstance(st, dict) else None  # None: not trained by rgd
    echo(f"student {kind} ({path}, training seed {seed}): tracking in-process ...")
    r = _track(art, data, cfg)
    row = {key: r.get(key) for key in ("clips", *METRICS)}
    row.update(artifact=path, training_seed=seed, per_clip=r["per_clip"])
    h = _heldout(art, data, cfg, heldout_fams, echo)
    g = split_families(r, cfg.heldout_families, h)
    g["saw_heldout"] = parts_that_saw(art.manifest, cfg.heldout_families)
    if h is not None:
        g["heldout_per_clip"] = h["per_clip"]
    return {"student": row, "generalization": g}


def _kind_result(runs: list[dict]) -> tuple[dict, dict]:
    """The student and generalization entries of one kind: one seed's as they are; over
    several, the means (and spreads) over seeds with each seed's result kept beside."""
    rows = [r["student"] for r in runs]
    gens = [r["generalization"] for r in runs]
    if len(runs) == 1:
        return rows[0], gens[0]
    student = {**over_seeds(rows), "artifact": [r["artifact"] for r in rows], "per_seed": rows,
               "per_clip": merged_clips([r["per_clip"] for r in rows]),
               "families": family_shares([r["per_clip"] for r in rows])}  # fmt: skip
    gen = {part: over_seeds([g[part] for g in gens]) for part in ("seen", "heldout")}
    for part in gen:
        gen[part]["families"] = gens[0][part]["families"]
    gen["saw_heldout"] = sorted({p for g in gens for p in g["saw_heldout"]},
                                key=TRAINED_PARTS.index)  # fmt: skip
    gen["per_seed"] = gens
    return student, gen


def _run(cfg: EvalAblationsConfig, work: Path, echo, t_start: float) -> dict:
    import torch

    from policies.artifact import load_artifact

    torch.set_num_threads(1)
    code = commit()  # before the plot, which may land in the repository
    arts = {"diffusion": list(cfg.diffusion_artifacts), "mlp": list(cfg.mlp_artifacts)}
    data = cfg.data
    if not cfg.quick and (data is None or not all(arts.values())):
        raise FileNotFoundError(
            "pass --data, --diffusion-artifacts and --mlp-artifacts (or --quick)"
        )
    if data is None:
        echo("quick: building a tiny data folder ...")
        data = quick_data(work / "data", ABLATION_FAMILIES)
    for kind in arts:
        if not arts[kind]:
            echo(f"quick: an untrained {kind} artifact in {work / f'artifact_{kind}'} ...")
            arts[kind] = [quick_artifact(work / f"artifact_{kind}", kind, cfg.seed)]
    loaded = {k: [load_artifact(p) for p in v] for k, v in arts.items()}
    for k, group in loaded.items():
        for path, a in zip(arts[k], group, strict=True):
            if a.manifest.student.kind != k:
                raise ValueError(f"{path}: its student is {a.manifest.student.kind!r}, not {k!r}")
    res: dict = {"student": {}, "generalization": {}}
    heldout_fams = heldout_present(data, cfg)
    for k, group in loaded.items():
        each = [_student_seed(a, p, k, data, cfg, heldout_fams, echo)
                for p, a in zip(arts[k], group, strict=True)]  # fmt: skip
        res["student"][k], res["generalization"][k] = _kind_result(each)
    if all(len(v) > 1 for v in arts.values()):
        res["student_difference"] = kind_difference(
            {k: v["per_seed"] for k, v in res["student"].items()}, "diffusion", "mlp"
        )
    curve_art = loaded["diffusion"][0]  # the DDIM curve: the first diffusion artifact
    res["ddim"] = ddim_curve(curve_art, data, cfg, echo)
    if cfg.plot:
        res["plot"] = str(plot_ddim(res["ddim"], cfg.plot, curve_art.manifest.name))
    runs: dict[tuple[bool, int], dict] = {}

    def teacher(cas: bool, n: int) -> dict:
        if (cas, n) not in runs:
            echo(f"teacher ({cfg.teacher_preset}): CAS {'on' if cas else 'off'}, {n} experts ...")
            runs[(cas, n)] = teacher_run(data, work / f"teacher_cas{int(cas)}_e{n}", cfg, cas, n)
        return runs[(cas, n)]

    res["cas"] = {"on": teacher(True, 5), "off": teacher(False, 5)} if cfg.cas else None
    res["experts"] = {str(n): teacher(True, n) for n in cfg.experts}
    res["head"] = head_comparison(cfg, work, echo) if cfg.head else {"not_run": HEAD_NOT_RUN}
    res.update(data=data, heldout_families=list(cfg.heldout_families), machine=machine(),
               commit=code, config=cfg.model_dump(mode="json"))  # fmt: skip
    return finish_report(res, cfg, t_start, markdown)


def _heldout_where(res: dict) -> str:
    cfg = res["config"]
    hs = cfg.get("heldout_split")
    if not hs or hs == cfg["split"]:
        return f" (split {cfg['split']})"
    return f" (seen: split {cfg['split']}; held out: every clip of theirs in split {hs})"


def _seed_label(r: dict) -> str:
    s = r["training_seed"]
    return f"training seed {s}" if s is not None else r["artifact"]


def _pm(v: dict, key: str) -> str:
    """``mean ± std`` over seeds."""
    return f"{fmt(v[key])} ± {fmt(v[key + '_std'])}"


def student_markdown(res: dict, names: dict[str, str]) -> str:
    """One row per student; with several seeds per kind, a row per seed, the mean ± std
    over seeds, the difference with its permutation p, and each family's share tracked."""
    head = ["Student", "Clips", "Succ. ↑", "E_mpjpe [rad] ↓", "E_mpkpe [m] ↓", "Jerk [rad] ↓"]
    rows = []
    for k, v in res["student"].items():
        if "per_seed" not in v:
            rows.append([names[k], v["clips"], v["success"], v["e_mpjpe"], v["e_mpkpe"],
                         v.get("action_jerk")])  # fmt: skip
            continue
        rows += [[f"{names[k]}, {_seed_label(r)}", r["clips"], r["success"], r["e_mpjpe"],
                  r["e_mpkpe"], r.get("action_jerk")] for r in v["per_seed"]]  # fmt: skip
        rows.append([f"**{names[k]}, mean ± std over {v['seeds']} seeds**", v["clips"],
                     _pm(v, "success"), _pm(v, "e_mpjpe"), _pm(v, "e_mpkpe"),
                     _pm(v, "action_jerk")])  # fmt: skip
    out = [md_table(head, rows)]
    d = res.get("student_difference")
    if d:
        out.append(
            f"Diffusion − MLP over seeds: success {d['success']:+.3f} (permutation p = "
            f"{fmt(d['success_p'])}), E_mpjpe {d['e_mpjpe']:+.4f} rad (p = {fmt(d['e_mpjpe_p'])}"
            f"), E_mpkpe {d['e_mpkpe']:+.4f} m (p = {fmt(d['e_mpkpe_p'])}), action jerk "
            f"{fmt(d.get('action_jerk'))} rad (p = {fmt(d.get('action_jerk_p'))})"
        )
    fams = {k: v["families"] for k, v in res["student"].items() if "per_seed" in v}
    if len(fams) == len(res["student"]):
        order = sorted(set().union(*fams.values()))
        out.append(md_table(["Family (share of seeds × clips tracked)", *(names[k] for k in fams)],
                            [[f, *(fams[k].get(f) for k in fams)] for f in order]))  # fmt: skip
    return "\n\n".join(out)


def markdown(res: dict) -> str:
    names = {"diffusion": "Diffusion student", "mlp": "MLP student"}
    stand = res.get("config", {}).get("start") == "stand"
    title = "**Student (Table 4, left)" + (
        ", every motion from standing at home**" if stand else "**"
    )
    parts = [title, student_markdown(res, names)]
    gen_rows = []
    for k, g in res["generalization"].items():
        s, h = g["seen"], g["heldout"]
        saw = g["saw_heldout"]
        unseen = "yes" if not saw else f"no ({', '.join(saw)} saw them)"
        gen_rows.append([names[k], unseen, s["clips"], s["success"], s["e_mpkpe"], h["clips"],
                         h["success"], h["e_mpkpe"]])  # fmt: skip
    parts += [
        f"**Generalization (Table 4, right)**: held-out families "
        f"{', '.join(res['heldout_families']) or '-'}" + _heldout_where(res),
        md_table(["Student", "Never seen", "Seen clips", "Seen succ.", "Seen E_mpkpe [m]",
                  "Held-out clips", "Held-out succ.", "Held-out E_mpkpe [m]"], gen_rows),
    ]  # fmt: skip
    ddim_rows = [
        [r["steps"], r["latency_ms"]["p50"], r["latency_ms"]["p99"], r["success"], r["e_mpkpe"],
         r.get("action_jerk")]
        if "latency_ms" in r else [r["steps"], r["not_run"], "", "", "", ""]
        for r in res["ddim"]
    ]  # fmt: skip
    if ddim_rows:
        parts += ["**DDIM steps vs tick latency vs success**",
                  md_table(["DDIM steps", "Tick p50 [ms]", "Tick p99 [ms]", "Succ. ↑",
                            "E_mpkpe [m] ↓", "Jerk [rad] ↓"], ddim_rows)]  # fmt: skip
    else:
        parts += ["**DDIM steps vs tick latency vs success**: not run (no --ddim-steps)"]
    t_head = ["Teacher", "Iterations", "Env steps", "Eval clips", "Succ. ↑", "E_mpjpe [rad] ↓",
              "E_mpkpe [m] ↓", "Wall [s]"]  # fmt: skip

    def trow(label, r):
        return [label, r["iterations"], r["env_steps"], r["eval_clips"], r["success"],
                r["e_mpjpe"], r["e_mpkpe"], r["wall_s"]]  # fmt: skip

    if res["cas"]:
        cas_rows = [trow("with CAS", res["cas"]["on"]), trow("without CAS", res["cas"]["off"])]
        parts += ["**Causal adaptive sampling (Table 6)**", md_table(t_head, cas_rows)]
    else:
        parts += ["**Causal adaptive sampling (Table 6)**: not run (--no-cas)"]
    if res["experts"]:
        e_rows = [trow(f"{n} expert" + ("" if n == "1" else "s"), r)
                  for n, r in res["experts"].items()]  # fmt: skip
        parts += ["**Number of experts**", md_table(t_head, e_rows)]
    else:
        parts += ["**Number of experts**: not run: compute (pass --experts 1,3,5,7)"]
    parts += ["**Diffusion head, MLP vs DiT (Table 5)**", head_markdown(res["head"])]
    return "\n\n".join(parts)
