"""``rgd eval tracking`` as a user runs it, in-process on untrained artifacts (and through
the LCM stack, marked ``lcm``)."""

from __future__ import annotations

import json
import math
import subprocess

import numpy as np
import pytest

from rgd import protocol
from rgd.daemon.replay import read_log
from tests.conftest import rgd_exe

KEYS = {"success", "e_mpjpe", "e_mpkpe", "clips", "families", "per_clip", "mode"}


def _check(res: dict, clips: int) -> None:
    assert set(res) >= KEYS
    assert res["clips"] == clips == len(res["per_clip"])
    assert 0.0 <= res["success"] <= 1.0
    for k in ("e_mpjpe", "e_mpkpe"):
        assert math.isfinite(res[k]) and res[k] >= 0.0
    assert sum(f["clips"] for f in res["families"].values()) == clips
    for row in res["per_clip"]:
        assert row["frames"] > 0 and isinstance(row["success"], bool)
        assert row["action_rate"] >= 0.0 and row["action_jerk"] >= 0.0  # commands recorded
    assert res["action_jerk"] == pytest.approx(np.mean([r["action_jerk"] for r in res["per_clip"]]))


def _eval(artifacts, data, *extra, timeout=240):
    return subprocess.run(
        [*rgd_exe(), "eval", "tracking", "--artifacts", artifacts, "--data", str(data),
         "--split", "test", "--preset", "quick", *extra],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def test_in_process_writes_well_formed_json_and_the_table(quick_artifacts, eval_data, tmp_path):
    out = tmp_path / "out.json"
    r = _eval(quick_artifacts, eval_data, "--json", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    _check(res, 2)
    assert res["mode"] == "in_process" and res["latents"] == "generate"
    assert res["artifact_name"] == "random-quick" and res["split"] == "test"
    assert set(res["families"]) == {"squat_test", "wave_test"}
    assert "E_mpkpe" in r.stdout and "jerk" in r.stdout
    assert "squat_test" in r.stdout and "wave_test" in r.stdout


def test_families_track_only_their_clips_and_a_misspelt_one_is_refused(
    quick_artifacts, eval_data, tmp_path
):
    out = tmp_path / "out.json"
    r = _eval(quick_artifacts, eval_data, "--families", "wave_test", "--json", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    _check(res, 1)
    assert res["only_families"] == ["wave_test"] and set(res["families"]) == {"wave_test"}
    assert "test: wave_test" in r.stdout
    r = _eval(quick_artifacts, eval_data, "--families", "wave_tset", "--json", str(out))
    assert r.returncode == 2 and "no clips of the families ['wave_tset']" in r.stderr
    assert json.loads(out.read_text())["only_families"] == ["wave_test"]  # left as it was


@pytest.mark.slow
def test_videos_of_the_best_and_worst_clip(quick_artifacts, eval_data, tmp_path):
    r = _eval(quick_artifacts, eval_data, "--quiet", "--video-dir", str(tmp_path / "vid"))
    assert r.returncode == 0, r.stderr[-3000:]
    vids = sorted(p.name for p in (tmp_path / "vid").glob("*.mp4"))
    assert len(vids) == 2 and vids[0].startswith("best_") and vids[1].startswith("worst_")
    assert all((tmp_path / "vid" / v).stat().st_size > 1000 for v in vids)


def test_missing_data_is_reported(quick_artifacts, tmp_path):
    r = subprocess.run(
        [*rgd_exe(), "eval", "tracking", "--artifacts", quick_artifacts, "--quiet"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 2 and "pass --data" in r.stderr


@pytest.mark.lcm
@pytest.mark.slow
def test_through_lcm_one_short_clip(lcm_netns, quick_artifacts, eval_data, tmp_path):
    out = tmp_path / "lcm.json"
    r = subprocess.run(
        [*rgd_exe(), "eval", "tracking", "--artifacts", quick_artifacts, "--data",
         str(eval_data), "--split", "test", "--clips", "1", "--through-lcm", "--gantry",
         "--lcm-url", lcm_netns, "--json", str(out), "--log-dir", str(tmp_path / "logs"),
         "--seed", "3"],
        capture_output=True, text=True, timeout=280,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    served = [json.loads(p.read_text()) for p in (tmp_path / "logs").rglob("serve_config.json")]
    assert served and all(c["seed"] == 3 for c in served)  # the idle latent at --seed
    logs = list((tmp_path / "logs").glob("session_*/rgd-*.lcmlog"))
    sent = [m for log in logs for m in read_log(log).of(protocol.PROMPT)]
    assert [m.seed for m in sent] == [3]  # clip 0's prompt carries seed + 0, as in-process
    res = json.loads(out.read_text())
    _check(res, 1)
    assert res["mode"] == "through_lcm" and res["not_run"] == {}
    host = res["host"]  # the machine's conditions, so a busy host's figures are told apart
    assert (
        host["daemon_ticks"] > 50 and 0 <= host["daemon_missed_deadlines"] <= host["daemon_ticks"]
    )
    assert host["cpu_steal_pct"] is None or 0 <= host["cpu_steal_pct"] <= 100
    assert "host: CPU steal" in r.stdout
    assert res["per_clip"][0]["frames"] == 60  # the 1.2 s reference at 50 Hz
    assert res["e_mpkpe"] < 1.0  # root-relative: a robot on the gantry stays within reach
    # the jerk is the daemon's own commands': every tick from the clip's start is in the log
    cmds = np.array([m.q for log in logs for m in read_log(log).of(protocol.LOWCMD)])
    assert 0.0 < res["per_clip"][0]["action_jerk"] < np.abs(np.diff(cmds, 2, axis=0)).max()


def test_stand_start_in_process_begins_at_home_with_the_reference_moved_there(
    quick_artifacts, eval_data
):
    """``--start stand``: each clip from a robot standing at home, as through LCM, and the
    reference moved to where it stands (as the LCM evaluation moves it)."""
    from policies.artifact import load_artifact
    from sim.g1_facts import G1
    from train.envs.motion_lib import MotionLibrary
    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.inprocess import run_inprocess
    from train.student.latents import clip_motions

    cfg = EvalTrackingConfig(artifacts=quick_artifacts, data=str(eval_data), start="stand")
    lib = MotionLibrary.from_dir(str(eval_data), "test", None)
    motions = clip_motions(str(eval_data), "test", None)
    rec = run_inprocess(load_artifact(quick_artifacts), lib, motions, cfg, str(eval_data))
    for c, r in rec.items():
        assert len(r["q"]) == int(lib.length[c])
        np.testing.assert_allclose(r["q"][0], G1.home_q, atol=1e-9)
        np.testing.assert_allclose(r["root_ref"][0, :2], r["root"][0, :2], atol=1e-9)
    with pytest.raises(ValueError, match="through LCM every motion starts standing"):
        EvalTrackingConfig(start="stand", through_lcm=True)


def test_ablations_track_from_standing_as_eval_tracking_does(quick_artifacts, eval_data):
    """``rgd eval ablations --start stand`` scores each clip as ``rgd eval tracking --start
    stand`` does, not as the clip-start default."""
    import train.compare.config  # noqa: F401  (registers the presets)
    from policies.artifact import load_artifact
    from rgd.config import preset
    from train.compare.ablations import _track
    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.runner import run_eval_tracking

    art = load_artifact(quick_artifacts)
    want = run_eval_tracking(
        EvalTrackingConfig(artifacts=quick_artifacts, data=str(eval_data), start="stand")
    )
    rows = {}
    for start in ("stand", "clip"):
        cfg = preset("eval.ablations", "quick", data=str(eval_data), start=start)
        rows[start] = [r["e_mpkpe"] for r in _track(art, str(eval_data), cfg)["per_clip"]]
    np.testing.assert_allclose(rows["stand"], [r["e_mpkpe"] for r in want["per_clip"]])
    assert not np.allclose(rows["clip"], rows["stand"])


def test_sim_seed_changes_the_latency_draws_not_the_motion(quick_artifacts, eval_data):
    """``sim_seed``: other latency draws in-process (the robot's path changes), the same
    generated motion (the reference it is measured against stays); default: ``seed``."""
    from policies.artifact import load_artifact
    from train.envs.motion_lib import MotionLibrary
    from train.eval_tracking.config import EvalTrackingConfig
    from train.eval_tracking.inprocess import run_inprocess
    from train.student.latents import clip_motions

    lib = MotionLibrary.from_dir(str(eval_data), "test", None)
    motions = clip_motions(str(eval_data), "test", None)
    art = load_artifact(quick_artifacts)

    def run(**kw):
        cfg = EvalTrackingConfig(artifacts=quick_artifacts, data=str(eval_data), **kw)
        return run_inprocess(art, lib, motions, cfg, str(eval_data))[0]

    base, same, other = run(), run(sim_seed=0), run(sim_seed=5)
    np.testing.assert_array_equal(base["q"], same["q"])
    np.testing.assert_array_equal(base["q_ref"], other["q_ref"])
    assert not np.allclose(base["q"], other["q"])
    with pytest.raises(ValueError, match="rgd sim draws live"):
        EvalTrackingConfig(sim_seed=1, through_lcm=True)
