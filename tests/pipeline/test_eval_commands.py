"""``rgd eval pipeline`` and ``rgd eval ablations`` as a user runs them, in quick mode on
untrained quick-size artifacts (the real export code) and a small data folder."""

from __future__ import annotations

import json
import math
import subprocess

import pytest

from tests.conftest import rgd_exe

STAGES = ("text", "generate", "decode", "retarget")
TRACK = ("success", "e_mpjpe", "e_mpkpe")


def _run(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run([*rgd_exe(), "eval", *args, "--quiet"], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def _finite(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def _check_pipeline(res: dict, where: tuple[str, ...], prompts: int) -> None:
    for name, pipe in (("implicit", "latent"), ("explicit", "explicit")):
        r = res[name]
        assert r["pipeline"] == pipe
        assert _finite(r["time_cost_s"]) and r["time_cost_s"] > 0
        assert _finite(r["full_motion_s"]) and r["full_motion_s"] >= r["time_cost_s"] * 0.5
        for w in where:
            st = r["stages_s"][w]
            assert set(STAGES) <= set(st) and _finite(st["wall"])
            # the stages add up to the end-to-end time, the rest is small and not negative
            other = st["wall"] - sum(st[s] for s in STAGES)
            assert 0.0 <= other <= 0.3 + 0.05 * st["wall"], (name, w, st)
            # through LCM a prompt can miss its run on a busy machine (then it is listed in
            # not_run with the reason and counts as a tracking failure); at least one ran
            n = len(r["per_prompt"][w])
            assert n == prompts if w == "in_process" else 1 <= n <= prompts
            tr = r["tracking"][w]
            assert tr["clips"] == prompts and 0.0 <= tr["success"] <= 1.0
            assert _finite(tr["e_mpjpe"]) and _finite(tr["e_mpkpe"])
        for k in TRACK:
            assert k in r
        if pipe == "latent":
            assert r["stages_s"]["in_process"]["decode"] == 0.0
        else:
            assert r["stages_s"]["in_process"]["decode"] > 0
            assert r["stages_s"]["in_process"]["retarget"] > 0
    assert _finite(res["speedup_first_action"])
    md = res["markdown"]
    assert md.count("| Explicit |") == len(where) and md.count("| Implicit (latent) |") == len(
        where
    )
    assert "First action [s]" in md and "Retargeting [s]" in md


@pytest.mark.slow
def test_eval_pipeline_quick_in_process(latent_artifacts, explicit_artifacts, pipe_data, tmp_path):
    out, md = tmp_path / "out.json", tmp_path / "table.md"
    r = _run("pipeline", "--quick", "--no-lcm", "--data", str(pipe_data), "--latent-artifacts",
             latent_artifacts, "--explicit-artifacts", explicit_artifacts, "--json", str(out),
             "--markdown", str(md))  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    _check_pipeline(res, ("in_process",), 2)
    assert md.read_text().strip() == res["markdown"].strip()
    assert "| Explicit | in-process |" in r.stdout
    assert res["prompts"] == [{"text": "squat test", "duration_s": 1.2},
                              {"text": "wave test", "duration_s": 1.0}]  # fmt: skip


@pytest.mark.lcm
@pytest.mark.slow
def test_eval_pipeline_quick_writes_time_costs_and_tracking_for_both(lcm_netns, tmp_path):
    """The acceptance command: ``rgd eval pipeline --quick --json out.json`` (artifacts and
    data made on the fly), in-process and through LCM."""
    out = tmp_path / "out.json"
    r = _run("pipeline", "--quick", "--json", str(out), "--lcm-url", lcm_netns,
             "--work-dir", str(tmp_path / "work"), timeout=900)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    _check_pipeline(res, ("in_process", "through_lcm"), 2)
    for name in ("implicit", "explicit"):
        assert res[name]["time_cost_from"] == "through_lcm"
        assert all(isinstance(v, str) and v for v in res[name]["not_run"].values())
        assert all(p["pipeline"] == res[name]["pipeline"]
                   for p in res[name]["per_prompt"]["through_lcm"])  # fmt: skip


def test_eval_pipeline_refuses_swapped_artifacts(latent_artifacts, explicit_artifacts, pipe_data):
    r = _run("pipeline", "--no-lcm", "--data", str(pipe_data), "--latent-artifacts",
             explicit_artifacts, "--explicit-artifacts", latent_artifacts, timeout=120)  # fmt: skip
    assert r.returncode == 2 and "cannot run the latent pipeline" in r.stderr, r.stderr[-2000:]
    r = _run("pipeline", "--no-lcm", timeout=120)
    assert r.returncode == 2 and "--quick" in r.stderr


@pytest.mark.slow
def test_eval_ablations_quick(latent_artifacts, mlp_artifacts, tmp_path):
    out, png = tmp_path / "abl.json", tmp_path / "ddim.png"
    r = _run("ablations", "--quick", "--diffusion-artifacts", latent_artifacts,
             "--mlp-artifacts", mlp_artifacts, "--experts", "1,3", "--ddim-steps", "1,2,10",
             "--heldout-split", "all", "--json", str(out), "--plot", str(png),
             "--work-dir", str(tmp_path / "w"))  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    assert set(res["student"]) == {"diffusion", "mlp"}
    clips = res["student"]["diffusion"]["clips"]
    assert clips == res["student"]["mlp"]["clips"] > 0
    for k in ("diffusion", "mlp"):
        g = res["generalization"][k]
        # seen families on the test split; the held-out one on every split: 3 clips and
        # their 3 mirror images
        spin_on_test = sum(r["family"] == "spin" for r in res["student"][k]["per_clip"])
        assert g["seen"]["clips"] + spin_on_test == clips and g["heldout"]["clips"] == 6
        assert g["heldout"]["families"] == ["spin"]  # the quick data's held-out family
        assert len(g["heldout_per_clip"]) == 6
        assert g["saw_heldout"] == ["autoencoder", "generator", "teacher", "student"]
    steps = [d["steps"] for d in res["ddim"]]
    assert steps == [1, 2, 10]
    lat = [d["latency_ms"]["p50"] for d in res["ddim"]]
    assert all(x > 0 for x in lat) and lat[-1] > lat[0]  # 10 DDIM steps cost more than 1
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert res["cas"]["on"]["cas"] is True and res["cas"]["off"]["cas"] is False
    for run in (res["cas"]["on"], res["cas"]["off"], *res["experts"].values()):
        assert run["iterations"] > 0 and 0.0 <= run["success"] <= 1.0
    assert set(res["experts"]) == {"1", "3"}
    assert "not run: compute" in res["head"]["not_run"]
    md = res["markdown"]
    assert "no (autoencoder, generator, teacher, student saw them)" in md
    assert "held out: every clip of theirs in split all" in md
    for title in ("Table 4, left", "Table 4, right", "DDIM steps", "Table 6", "experts",
                  "Table 5"):  # fmt: skip
        assert title in md


def test_head_comparison_trains_both_heads_and_tabulates_them(tmp_path):
    """Table 5 at toy size: one generator per head kind on one AE and evaluator."""
    import train.compare.config  # noqa: F401
    from rgd.config import preset
    from train.compare.head import head_comparison, head_markdown

    cfg = preset("eval.ablations", "quick", head=True, head_steps=8, head_replications=1)
    res = head_comparison(cfg, tmp_path, lambda m: None)
    assert set(res["rows"]) == {"mlp", "dit"}
    for kind, r in res["rows"].items():
        assert r["head"] == kind and r["steps"] == 8 and r["head_params"] > 0
        assert 0.0 <= r["r_precision_top3"] <= 1.0 and r["fid"] >= 0.0
    assert res["rows"]["dit"]["depth"] == cfg.dit_depth
    md = head_markdown(res)
    assert "DiT" in md and "Ground truth" in md and md.count("\n") == 4 and "motions/s" in md
