"""The training loop: resume continues exactly, NaN stops with where it happened, the run
folder holds what it promises."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from sim.g1_motion import MotionFileError
from tests.teacher.conftest import quick_config
from train.teacher.dist import Dist
from train.teacher.runner import TeacherTrainer, TrainingStopped, run_train_teacher

NONDET = ("perf/",)  # wall-clock rates


def _same_rows(a: dict, b: dict) -> None:
    keys = [k for k in a if not k.startswith(NONDET)]
    assert keys == [k for k in b if not k.startswith(NONDET)]
    for k in keys:
        assert a[k] == b[k], k


def _same_params(a: TeacherTrainer, b: TeacherTrainer) -> None:
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


def test_resume_gives_the_same_next_iteration(dataset, tmp_path):
    kw = {"stage1_iters": 2, "stage2_iters": 2, "eval_every": 0, "save_every": 100}
    straight = TeacherTrainer(quick_config(dataset, tmp_path / "a", **kw), Dist())
    rows_a = [straight.iterate() for _ in range(2)]
    straight.maybe_filter()  # stage 1 -> filter -> general teacher
    rows_a.append(straight.iterate())

    first = TeacherTrainer(quick_config(dataset, tmp_path / "b", **kw), Dist())
    for _ in range(2):
        first.iterate()
    first.save()
    first.close()
    resumed = TeacherTrainer(quick_config(dataset, tmp_path / "b", **kw), Dist(), resume=True)
    assert resumed.iteration == 2
    resumed.maybe_filter()
    row = resumed.iterate()
    _same_rows(rows_a[2], row)
    _same_params(straight, resumed)
    assert row["stage"] == "general"
    straight.close()
    resumed.close()


def test_nan_stops_naming_iteration_and_env_and_keeps_the_checkpoint(dataset, tmp_path):
    tr = TeacherTrainer(quick_config(dataset, tmp_path, eval_every=0), Dist())
    tr.iterate()
    tr.save()
    tr.env.obs[5, 3] = float("nan")  # a corrupted observation of env 5
    with pytest.raises(TrainingStopped) as e:
        tr.iterate()
    msg = str(e.value)
    assert "iteration 1, step 0, environment 5" in msg and "ckpt_000001.pt" in msg
    assert "non-finite observation" in msg
    latest = json.loads((tmp_path / "checkpoints" / "latest.json").read_text())
    assert latest["iteration"] == 1
    tr.close()


def test_keep_evaluated_keeps_every_evaluated_network_past_pruning(dataset, tmp_path):
    from train.teacher import checkpoint as ck

    cfg = quick_config(dataset, tmp_path, stage1_iters=3, stage2_iters=0, eval_every=1,
                       eval_clips=1, eval_latency_ms=0, save_every=1, keep_checkpoints=1,
                       keep_evaluated=True)  # fmt: skip
    run_train_teacher(cfg)
    assert len(list((tmp_path / "checkpoints").glob("ckpt_??????.pt"))) == 1  # pruned
    kept = sorted((tmp_path / "evaluated").glob("*.pt"))
    assert [p.name for p in kept] == [f"teacher_00000{i}.pt" for i in (1, 2, 3)]
    blobs = [torch.load(p, weights_only=False) for p in kept]
    assert [b["iteration"] for b in blobs] == [1, 2, 3]
    final = torch.load(tmp_path / "teacher.pt", weights_only=False)["state_dict"]
    for k, v in final.items():  # the last evaluated network is the final one, not another
        torch.testing.assert_close(blobs[-1]["state_dict"][k], v, rtol=0, atol=0)
    k = next(k for k, v in final.items() if v.is_floating_point() and "weight" in k)
    assert not torch.equal(blobs[0]["state_dict"][k], final[k])  # PPO moved it since
    assert ck.load_teacher(kept[0])[1]["num_envs"] == cfg.env.num_envs  # loads as a teacher


def test_run_writes_config_metrics_checkpoints_filter_and_teacher(dataset, tmp_path):
    cfg = quick_config(
        dataset, tmp_path, stage1_iters=2, stage2_iters=1, eval_every=3, eval_latency_ms=0
    )
    res = run_train_teacher(cfg)
    assert res["status"] == "finished" and res["iteration"] == 3 and res["stage"] == "general"
    assert json.loads((tmp_path / "config.json").read_text())["stage1_iters"] == 2
    rows = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    for key in ("reward/feet_pos", "reward/termination", "cas/max_weight",
                "curriculum/threshold_m", "perf/env_steps_per_s", "loss/value"):  # fmt: skip
        assert key in rows[0], key
    assert "eval/success" in rows[-1] and "eval/e_mpkpe" in rows[-1]
    held_out = json.loads((tmp_path / "eval" / "eval_000003.json").read_text())
    assert held_out["latency_ms"] == [0.0, 0.0]  # eval_latency_ms, not rgd sim's 18:30
    filt = json.loads((tmp_path / "filter.json").read_text())
    assert filt["clips"] == 3 and filt["threshold"] == 0.6
    assert all({"e_key", "e_dof", "e", "kept"} <= set(r) for r in filt["all"])
    assert (tmp_path / "teacher.pt").is_file()
    assert rows[-1]["eval/best"] is True  # the first evaluation is the best so far
    assert json.loads((tmp_path / "best.json").read_text())["iteration"] == 3
    assert list((tmp_path / "tb").iterdir())
    from train.teacher.curves import (
        clip_grid,
        eval_series,
        load_rows,
        plot,
        plot_clips,
        series,
        table,
    )

    assert plot([tmp_path]).stat().st_size > 1000
    names, its, grid = clip_grid(tmp_path)
    assert list(its) == [3] and grid.shape == (len(names), 1) and len(names) >= 1
    assert np.all((grid >= 0) & (grid <= 1))
    assert plot_clips(tmp_path, tmp_path / "clips.png").stat().st_size > 1000
    assert plot([tmp_path, tmp_path], tmp_path / "cmp.png").stat().st_size > 1000
    steps, _ = series(rows, "episode/return", "env-steps")
    per_iter = cfg.env.num_envs * cfg.ppo.steps_per_env
    assert list(steps) == [per_iter * r["iteration"] for r in rows if "episode/return" in r]
    assert plot([tmp_path], tmp_path / "steps.png", x="env-steps").stat().st_size > 1000
    assert table(load_rows(tmp_path), every=2).count("\n") == 2
    (ev,) = eval_series(tmp_path)["evaluations"]
    assert ev["iteration"] == 3 and ev["success"] == pytest.approx(
        rows[-1]["eval/success"], abs=1e-4
    )
    assert ev["clips"] == len(names) and set(ev["succeeded"]) <= set(names)


def test_load_teacher_from_run_and_checkpoint(dataset, tmp_path):
    from train.teacher.checkpoint import load_teacher

    cfg = quick_config(dataset, tmp_path, stage1_iters=2, stage2_iters=0, eval_every=0)
    run_train_teacher(cfg)
    final, env = load_teacher(tmp_path)
    ckpt, _ = load_teacher(tmp_path / "checkpoints" / "ckpt_000002.pt")
    assert env["num_envs"] == cfg.env.num_envs
    x = torch.randn(4, final.cfg.obs_dim)
    assert torch.equal(final(x), ckpt(x))
    with pytest.raises(ValueError, match=r"ckpt_000002\.rank0\.pt: not a teacher"):
        load_teacher(tmp_path / "checkpoints" / "ckpt_000002.rank0.pt")


def test_init_from_starts_with_that_policy_and_fresh_training_state(dataset, tmp_path):
    from train.teacher.runner import InitMismatch

    kw = {"stage1_iters": 3, "stage2_iters": 0, "eval_every": 0, "save_every": 100}
    src = TeacherTrainer(quick_config(dataset, tmp_path / "src", **kw), Dist())
    for _ in range(3):
        src.iterate()
    src.save()
    src.close()
    warm = TeacherTrainer(
        quick_config(dataset, tmp_path / "warm", **kw, init_from=str(tmp_path / "src")), Dist()
    )
    _same_params(src, warm)  # weights, action std and normalizer statistics
    assert warm.iteration == 0 and warm.ppo.opt.state_dict()["state"] == {}
    warm.iterate()
    warm.close()
    net = {**quick_config(dataset, tmp_path / "x").net.model_dump(), "num_experts": 2}
    with pytest.raises(InitMismatch, match=r"differs in \['num_experts'\]"):
        TeacherTrainer(
            quick_config(dataset, tmp_path / "bad", init_from=str(tmp_path / "src"), net=net),
            Dist(),
        )


def test_slowed_copies_join_the_training_clips_and_are_trained_on(dataset, tmp_path):
    kw = {"stage1_iters": 1, "stage2_iters": 0, "eval_every": 0, "save_every": 100}
    sc = {"speeds": (0.5,), "families": ("squat",)}
    tr = TeacherTrainer(quick_config(dataset, tmp_path, **kw, slow_copies=sc), Dist())
    names = tr.lib_all.names
    assert names[-1] == "squat@0.5x" and len(names) == 4
    assert tr.lib_all.length[-1] == 2 * (tr.lib_all.length[names.index("squat")] - 1) + 1
    tr.iterate()
    tr.close()


def test_the_best_evaluation_keeps_its_networks_through_resume(dataset, tmp_path):
    from train.teacher.checkpoint import load_teacher

    kw = {"eval_every": 0, "save_every": 100}
    tr = TeacherTrainer(quick_config(dataset, tmp_path, **kw), Dist())
    tr.iterate()
    at_1 = {k: v.clone() for k, v in tr.policy.state_dict().items()}
    assert tr.keep_best({"clips": 4, "success": 0.25, "tracked": 0.5})
    tr.iterate()
    assert not tr.keep_best({"clips": 4, "success": 0.25, "tracked": 0.5})  # a tie: earlier
    assert not tr.keep_best({"clips": 4, "success": 0.0, "tracked": 0.9})  # success first
    best = json.loads((tmp_path / "best.json").read_text())
    assert best["iteration"] == 1 and best["key"] == [0.25, 0.5]
    kept, _ = load_teacher(tmp_path / "best_teacher.pt")
    for k, v in kept.state_dict().items():
        assert torch.equal(v, at_1[k]), k
    tr.save()
    tr.close()

    resumed = TeacherTrainer(quick_config(dataset, tmp_path, **kw), Dist(), resume=True)
    assert not resumed.keep_best({"clips": 4, "success": 0.25, "tracked": 0.4})
    assert resumed.keep_best({"clips": 4, "success": 0.25, "tracked": 0.75})  # tracked breaks it
    assert json.loads((tmp_path / "best.json").read_text())["iteration"] == 2
    resumed.close()
    fresh = TeacherTrainer(quick_config(dataset, tmp_path, **kw), Dist())
    assert not (tmp_path / "best.json").exists() and not (tmp_path / "best_teacher.pt").exists()
    fresh.close()


def test_a_data_folder_without_the_evaluation_split_is_refused_naming_it(dataset, tmp_path):
    # the default pick is on val: a folder without one says so instead of skipping the pick
    with pytest.raises(MotionFileError, match="no split 'holdout' .*lists test, train, val"):
        TeacherTrainer(quick_config(dataset, tmp_path, eval_split="holdout"), Dist())


def test_batch_schedule_grows_the_envs_from_the_best_networks_and_resumes(dataset, tmp_path):
    from train.teacher.checkpoint import load_teacher

    kw = {"stage1_iters": 4, "stage2_iters": 0, "eval_every": 0, "save_every": 100,
          "batch_schedule": [[2, 12]]}  # fmt: skip
    tr = TeacherTrainer(quick_config(dataset, tmp_path, **kw), Dist())
    steps = tr.cfg.ppo.steps_per_env
    assert tr.env.n == 8 and not tr.maybe_grow_batch()
    tr.iterate()
    assert tr.keep_best({"clips": 4, "success": 0.5, "tracked": 0.5})
    best, _ = load_teacher(tmp_path / "best_teacher.pt")
    row = tr.iterate()
    assert row["batch/num_envs"] == 8 and tr.ppo.opt.state_dict()["state"] != {}
    assert tr.maybe_grow_batch()  # iteration 2: 12 envs, from iteration 1's networks
    assert tr.env.n == 12 and tr.buf.r.obs.shape[1] == 12
    for k, v in best.state_dict().items():
        assert torch.equal(tr.policy.state_dict()[k], v), k
    assert tr.ppo.opt.state_dict()["state"] == {}
    row = tr.iterate()
    assert row["batch/num_envs"] == 12
    assert row["perf/env_steps"] == (2 * 8 + 12) * steps
    assert not tr.maybe_grow_batch()
    tr.save()
    tr.close()

    resumed = TeacherTrainer(quick_config(dataset, tmp_path, **kw), Dist(), resume=True)
    assert resumed.iteration == 3 and resumed.env.n == 12 and not resumed.maybe_grow_batch()
    assert resumed.iterate()["perf/env_steps"] == (2 * 8 + 2 * 12) * steps
    resumed.close()


def test_run_train_teacher_follows_the_batch_schedule(dataset, tmp_path):
    kw = {"stage1_iters": 3, "stage2_iters": 0, "eval_every": 1, "save_every": 100,
          "batch_schedule": [[1, 10], [2, 12]]}  # fmt: skip
    run_train_teacher(quick_config(dataset, tmp_path, **kw))
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").open()]
    assert [r["batch/num_envs"] for r in rows] == [8, 10, 12]


@pytest.mark.parametrize(
    "schedule, match",
    [([[5, 16], [5, 32]], "ascend"), ([[0, 16]], "ascend"), ([[5, 9000]], r"\[1, 8192\]")],
)
def test_a_bad_batch_schedule_is_refused(dataset, tmp_path, schedule, match):
    with pytest.raises(ValueError, match=match):
        quick_config(dataset, tmp_path, batch_schedule=schedule)
