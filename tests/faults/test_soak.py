"""A short soak (CI runs 2 minutes; docs/reliability.md reports 30): sim + daemon with a prompt
every few seconds."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from rgd.daemon.soak import SoakConfig, run_soak
from tests.faults.rig import record

pytestmark = [pytest.mark.lcm, pytest.mark.faults, pytest.mark.realtime]


def test_soak(lcm_netns, random_artifacts):
    minutes = float(os.environ.get("RGD_SOAK_MINUTES", "2"))
    rt = int(os.environ["RGD_SOAK_RT_PRIORITY"]) if os.environ.get("RGD_SOAK_RT_PRIORITY") else None
    r = run_soak(
        SoakConfig(
            minutes=minutes,
            artifacts=random_artifacts,
            gantry=True,
            lcm_url=lcm_netns,
            rt_priority=rt,
        ),
        echo=lambda m: None,
    )
    with_stall = r["faults_with_machine_stall"] or [False] * len(r["faults"])
    ours = [f for f, hit in zip(r["faults"], with_stall, strict=True) if not hit]
    record(
        f"soak {minutes:g} min" + (f", --rt-priority {rt}" if rt else ""),
        f"{r['prompts_ok']} prompts finished, faults {r['faults']} "
        f"({len(r['faults']) - len(ours)} with a machine stall), "
        f"RSS growth {r['rss_growth_pct']:.1f}%, {r['missed_deadlines']} missed deadlines, "
        f"jitter p99 {r['jitter_p99_ms']} ms, {r['late_wakeups']} late wake-ups "
        f"({r['late_wakeups_with_machine_stall']} with a machine stall)",
    )
    text = json.dumps(r, indent=1)  # what `rgd soak --json` writes: plain JSON, nothing internal
    assert not [k for k in r if k.startswith("_")]
    if out := os.environ.get("RGD_SOAK_JSON"):
        Path(out).write_text(text)
    # a fault that the independent probe saw the machine cause too is the safety layer doing
    # its job on a host that missed real time; any other fault is ours
    assert ours == [], (ours, r["stalls"], r["machine"])
    assert r["final_state"] == "IDLE"
    assert r["prompts_sent"] >= minutes * 60 / 4 - 1
    assert set(r["prompt_outcomes"]) <= {"finished", "preempted"}, r["prompt_outcomes"]
    assert r["prompts_ok"] >= 0.8 * r["prompts_sent"]
    assert r["rss_growth_pct"] < 5.0
    assert r["ticks"] >= 0.95 * minutes * 60 * 50


def test_soak_cli_writes_the_acceptance_json(lcm_netns, random_artifacts, tmp_path):
    """`rgd soak --minutes M --json out.json` (issue 9's acceptance command), a short run."""
    import subprocess

    from tests.conftest import rgd_exe

    out = tmp_path / "soak.json"
    r = subprocess.run(
        [*rgd_exe(), "soak", "--minutes", "0.25", "--artifacts", random_artifacts, "--gantry",
         "--lcm-url", lcm_netns, "--json", str(out)],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    for k in ("missed_deadlines", "rss_growth_pct", "faults", "prompts_ok", "prompts_rejected"):
        assert k in res, k
    assert res["prompts_ok"] >= 1 and isinstance(res["faults"], list)
