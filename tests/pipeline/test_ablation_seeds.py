"""``rgd eval ablations`` with one artifact per training seed: means and spreads over seeds,
the exact permutation test, per-clip and per-family shares, and the run end to end."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from train.compare.seeds import (
    family_shares,
    kind_difference,
    merged_clips,
    over_seeds,
    permutation_p,
)


def _exact_p(a, b) -> float:
    """Every split of the pooled seeds into groups of len(a) and len(b), counted by hand."""
    pool, n = np.array(a + b), len(a)
    obs = abs(np.mean(a) - np.mean(b))
    diffs = [abs(pool[list(i)].mean() - np.delete(pool, list(i)).mean())
             for i in itertools.combinations(range(len(pool)), n)]  # fmt: skip
    return float(np.mean([d >= obs - 1e-12 for d in diffs]))


def test_permutation_p_is_the_exact_test():
    a, b = [0.56, 0.50, 0.53], [0.41, 0.44, 0.47]
    assert permutation_p(a, b) == pytest.approx(0.1)  # the 2 most extreme of 20 splits
    assert permutation_p(a, b) == pytest.approx(_exact_p(a, b))
    a, b = [0.56, 0.50, 0.62, 0.47], [0.50, 0.59, 0.50, 0.62]
    assert permutation_p(a, b) == pytest.approx(_exact_p(a, b))
    assert permutation_p([0.5, 0.5], [0.5, 0.5]) == pytest.approx(1.0)
    assert permutation_p([0.5], [0.4, 0.6]) is None  # one seed: no test


def _clip(name, fam, ok, e):
    return {"name": name, "family": fam, "success": ok, "tracked": 1.0 if ok else 0.5,
            "e_mpjpe": e, "e_mpkpe": e / 2}  # fmt: skip


def test_over_seeds_merged_clips_and_family_shares_by_hand():
    s0 = [_clip("a", "walk", True, 0.2), _clip("b", "wave", False, 0.4)]
    s1 = [_clip("a", "walk", False, 0.3), _clip("b", "wave", False, 0.2)]
    rows = [{"clips": 2, "success": 0.5, "e_mpjpe": 0.3, "e_mpkpe": 0.15},
            {"clips": 2, "success": 0.0, "e_mpjpe": 0.25, "e_mpkpe": 0.125}]  # fmt: skip
    o = over_seeds(rows)
    assert o["seeds"] == 2 and o["clips"] == 2
    assert o["success"] == pytest.approx(0.25)
    assert o["success_std"] == pytest.approx(np.sqrt(0.125))  # sample std of 0.5 and 0
    m = merged_clips([s0, s1])
    assert [r["success"] for r in m] == [0.5, 0.0]
    assert m[0]["tracked"] == pytest.approx(0.75) and m[1]["e_mpjpe"] == pytest.approx(0.3)
    assert family_shares([s0, s1]) == {"walk": 0.5, "wave": 0.0}
    with pytest.raises(ValueError, match="other clips"):
        merged_clips([s0, s1[::-1]])
    d = kind_difference({"x": rows, "y": rows[::-1]}, "x", "y")
    assert d["success"] == pytest.approx(0.0) and d["success_p"] == pytest.approx(1.0)


def test_ablations_over_seeds_end_to_end(tmp_path):
    """Two untrained artifacts per kind (seeds 0 and 1) on the quick data."""
    import train.compare.config  # noqa: F401
    from rgd.config import preset
    from train.compare.ablations import run_eval_ablations
    from train.compare.common import quick_artifact

    arts = {k: [quick_artifact(tmp_path / f"{k}{s}", k, s) for s in (0, 1)]
            for k in ("diffusion", "mlp")}  # fmt: skip
    cfg = preset("eval.ablations", "quick", diffusion_artifacts=",".join(arts["diffusion"]),
                 mlp_artifacts=arts["mlp"], clips=2, ddim_steps=(1,), latency_iters=20,
                 experts=(), cas=False, work_dir=str(tmp_path / "w"))  # fmt: skip
    res = run_eval_ablations(cfg)
    for k in ("diffusion", "mlp"):
        v = res["student"][k]
        assert v["seeds"] == 2 and v["artifact"] == arts[k]
        assert [r["artifact"] for r in v["per_seed"]] == arts[k]
        assert v["success"] == pytest.approx(np.mean([r["success"] for r in v["per_seed"]]))
        assert v["e_mpkpe"] == pytest.approx(np.mean([r["e_mpkpe"] for r in v["per_seed"]]))
        jerk = [r["action_jerk"] for r in v["per_seed"]]
        assert v["action_jerk"] == pytest.approx(np.mean(jerk)) and min(jerk) > 0.0
        assert len(v["per_clip"]) == v["clips"] == 2
        assert len(res["generalization"][k]["per_seed"]) == 2
    d = res["student_difference"]
    assert d["of"] == "diffusion - mlp" and 0.0 < d["e_mpkpe_p"] <= 1.0
    md = res["markdown"]
    assert "mean ± std over 2 seeds" in md and "permutation p" in md and "Jerk [rad]" in md
    assert res["ddim"][0]["action_jerk"] > 0.0 and "action jerk" in md
    assert "share of seeds × clips tracked" in md
