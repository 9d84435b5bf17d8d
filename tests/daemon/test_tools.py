"""The stack tools end to end (issue 3's acceptance commands): ``rgd demo`` writes a playable
MP4 and ``rgd latency`` its JSON, from a folder with no trained ``artifacts/default``
(announced placeholders, robot on the gantry) and, in the repository, with the shipped one
(on the floor, standing after the motion); and how the tools pick artifacts and gantry."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from rgd.daemon.demo import format_demo, host_timing
from rgd.daemon.tool_artifacts import resolve_tool_artifacts
from tests.conftest import rgd_exe


def _trained_copy(random_artifacts: str, dst: Path) -> str:
    """The random artifact with a manifest that no longer says placeholder."""
    shutil.copytree(random_artifacts, dst)
    m = json.loads((dst / "manifest.json").read_text())
    m["training_config"] = {"student": "runs/student", "generator": "runs/generator"}
    (dst / "manifest.json").write_text(json.dumps(m))
    return str(dst)


def test_gantry_follows_the_student(random_artifacts, tmp_path):
    said: list[str] = []
    assert resolve_tool_artifacts(random_artifacts, None, said.append) == (random_artifacts, True)
    assert "untrained" in said[0] and "gantry" in said[0]
    assert resolve_tool_artifacts(random_artifacts, False, said.append) == (
        random_artifacts,
        False,
    )
    trained = _trained_copy(random_artifacts, tmp_path / "trained")
    said.clear()
    assert resolve_tool_artifacts(trained, None, said.append) == (trained, False)
    assert said == []


def test_missing_artifacts_pass_through_to_the_loader(tmp_path):
    missing = str(tmp_path / "nope")
    assert resolve_tool_artifacts(missing, None, lambda m: None) == (missing, False)
    assert not Path(missing).exists()  # only the default path gets placeholders


def _summary(lat_p99: float, period_p99: float, misses: int = 0) -> dict:
    """``replay.summarize``'s timing fields for a 20 s session."""
    return {
        "latency_ms": {"n": 1000, "p50": 24.5, "p99": lat_p99, "max": lat_p99 + 5.0},
        "command_period_ms": {"n": 1000, "p50": 20.0, "p99": period_p99, "max": period_p99},
        "deadline_misses": misses,
    }


def _demo_result(timing: dict) -> dict:
    return {
        "prompt": "wave", "artifacts": "artifacts/default", "gantry": False,
        "events": ["accepted", "started", "finished"], "prompt_to_first_action_ms": 60.0,
        "first_token_ms": 20.0, "full_latent_ms": 200.0, "motion_s": 2.0,
        "end_reason": "", "stayed_up": False, "pelvis_height_min": 0.3,
        "faults": ["tilt"], "timing": timing, "video": "run.mp4", "log": "s/session.lcm",
    }  # fmt: skip


def test_demo_says_when_the_host_not_the_policy_ran_late():
    window = (18.0, 30.0)
    on_time = host_timing(_summary(lat_p99=48.0, period_p99=21.0), window)
    assert on_time["host_late"] is None  # within the window + one 20 ms control period
    assert "WARNING" not in format_demo(_demo_result(on_time))
    assert "p50 24.5 / p99 48.0 ms (the sim adds 18-30)" in format_demo(_demo_result(on_time))
    assert "motion            2.0 s\n" in format_demo(_demo_result(on_time))

    slow_link = host_timing(_summary(lat_p99=77.0, period_p99=21.0, misses=3), window)
    assert slow_link["host_late"] == "commands reached the robot 77 ms after publishing (p99)"
    text = format_demo(_demo_result(slow_link))
    assert "WARNING           this host ran late: commands reached the robot 77 ms" in text
    assert "3 missed deadlines" in text and "rgd replay s/session.lcm" in text

    skipping_loop = host_timing(_summary(lat_p99=31.0, period_p99=41.0), window)
    assert skipping_loop["host_late"] == "the control loop published 41 ms apart (p99)"
    # an empty session (no commands) has no percentiles and no verdict
    empty = {"latency_ms": {"n": 0}, "command_period_ms": {"n": 0}, "deadline_misses": None}
    assert host_timing(empty, window)["host_late"] is None

    stolen = host_timing(_summary(lat_p99=31.0, period_p99=21.0), window, steal=6.5)
    assert stolen["host_late"] == "the hypervisor took 6.5 % of the CPU time (steal)"
    assert "CPU steal 6.5 %" in format_demo(_demo_result(stolen))
    quiet = host_timing(_summary(lat_p99=31.0, period_p99=21.0), window, steal=0.4)
    assert quiet["host_late"] is None and "CPU steal 0.4 %" in format_demo(_demo_result(quiet))
    empty_text = format_demo(_demo_result(host_timing(empty, window)))
    assert "p50 - / p99 - ms" in empty_text and "- missed deadlines" in empty_text
    assert "CPU steal -" in empty_text


@pytest.mark.lcm
@pytest.mark.realtime
def test_demo_on_a_fresh_checkout_writes_a_playable_mp4(lcm_netns, tmp_path):
    import imageio.v3 as iio

    r = subprocess.run(
        [*rgd_exe(), "demo", "wave your right hand", "--out", "run.mp4", "--duration", "1",
         "--lcm-url", lcm_netns, "--json"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "WARNING: no trained artifacts at artifacts/default" in r.stderr
    assert "hanging it on the sim's gantry" in r.stderr
    res = json.loads(r.stdout)
    assert res["artifacts"] == "artifacts/random" and res["gantry"] is True
    assert (tmp_path / "artifacts/random/manifest.json").is_file()
    assert res["events"][:2] == ["accepted", "started"] and "finished" in res["events"]
    frames = list(iio.imiter(tmp_path / "run.mp4"))
    assert len(frames) >= 25 and frames[0].ndim == 3 and frames[0].std() > 1.0


@pytest.mark.lcm
@pytest.mark.realtime
def test_demo_in_the_repository_runs_the_shipped_artifacts_on_the_floor(lcm_netns, tmp_path):
    from tests.conftest import REPO

    r = subprocess.run(
        [*rgd_exe(), "demo", "wave your right hand", "--out", str(tmp_path / "run.mp4"),
         "--duration", "2", "--lcm-url", lcm_netns, "--json"],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "WARNING" not in r.stderr and "gantry" not in r.stderr
    res = json.loads(r.stdout)
    assert res["artifacts"] == "artifacts/default" and res["gantry"] is False
    assert res["events"] == ["accepted", "started", "finished"] and res["faults"] == []
    assert res["stayed_up"] and res["pelvis_height_min"] > 0.65
    lat = res["timing"]["latency_ms"]
    assert lat["n"] > 100 and lat["p50"] >= 18.0  # never sooner than the sim's own delay
    assert 0.0 <= res["timing"]["cpu_steal_pct"] < 100.0  # measured over the run (Linux)


@pytest.mark.lcm
@pytest.mark.realtime
def test_latency_writes_the_acceptance_fields(lcm_netns, random_artifacts, tmp_path):
    out = tmp_path / "out.json"
    r = subprocess.run(
        [*rgd_exe(), "latency", "--duration", "4", "--student-iters", "50",
         "--student-cold-iters", "10", "--artifacts",
         random_artifacts, "--json", str(out), "--lcm-url", lcm_netns],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    for k in ("student_p99_ms", "loop_jitter_p99_ms", "missed_deadlines",
              "prompt_to_first_action_ms", "state_to_applied_ms_p50"):  # fmt: skip
        assert res[k] is not None, k
    assert res["gantry"] is True and res["student_p99_ms"] > 0
    assert res["student_cold_ms"]["n"] == 10 and res["student_cold_ms"]["p50"] > 0
    assert "once per period (cold)" in r.stdout
    assert res["late_wakeups"] >= 0 and res["late_wakeups_with_machine_stall"] is not None
    assert 17.0 <= res["state_to_applied_ms_p50"] <= 60.0
