"""The CLI surface and typed config."""

from __future__ import annotations

import subprocess

import pytest
from pydantic import ValidationError

from sim.config import G1SimConfig, SimRunConfig, parse_latency_ms
from tests.conftest import rgd_exe


def test_help_lists_commands():
    r = subprocess.run([*rgd_exe(), "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "sim" in r.stdout


def test_sim_help_uses_config_descriptions():
    r = subprocess.run([*rgd_exe(), "sim", "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "Probability that a command is lost" in r.stdout


@pytest.mark.parametrize(
    "text,expect", [("18:30", (18.0, 30.0)), ("25", (25.0, 25.0)), ("0", (0.0, 0.0))]
)
def test_latency_parse(text, expect):
    assert parse_latency_ms(text) == expect
    assert G1SimConfig(latency_ms=text).latency_ms == expect


@pytest.mark.parametrize(
    "kw",
    [
        {"latency_ms": "30:18"},
        {"latency_ms": "a:b"},
        {"drop_prob": 1.5},
        {"physics_dt": 0.003},
        {"unknown_field": 1},
        {"start": "sideways"},
    ],
)
def test_bad_config_rejected(kw):
    with pytest.raises((ValidationError, ValueError)):
        G1SimConfig(**kw)


def test_config_frozen_and_saved(tmp_path):
    cfg = SimRunConfig(duration_s=3.0)
    with pytest.raises(ValidationError):
        cfg.duration_s = 4.0
    p = cfg.save(tmp_path / "cfg.json")
    assert SimRunConfig.load(p) == cfg


def test_bad_cli_option_is_a_clear_error():
    r = subprocess.run(
        [*rgd_exe(), "sim", "--latency-ms", "40:10", "--duration", "1"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "latency" in r.stderr


BAD_URL = "udpm://999.1.1.1:7667"  # LCM refuses it while parsing: no socket, no network touched
GOOD_URL = "udpm://239.255.76.67:7699?ttl=0"


@pytest.mark.parametrize(
    "args",
    [
        ["status", "--lcm-url", BAD_URL],
        ["prompt", "wave", "--lcm-url", BAD_URL],
        ["estop", "--lcm-url", BAD_URL],
        ["sim", "--duration", "1", "--quiet", "--lcm-url", BAD_URL],
        ["netem", "--robot-url", BAD_URL, "--controller-url", GOOD_URL, "--duration", "1"],
    ],
    ids=lambda a: a[0],
)
def test_bad_lcm_url_is_one_line_naming_it(args):
    """Every command that opens LCM turns a URL LCM refuses into exit 2 and one rgd line
    naming the URL, not a traceback (LCM's C library may print its own line before it)."""
    r = subprocess.run([*rgd_exe(), *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    ours = [ln for ln in r.stderr.splitlines() if ln.startswith("rgd:")]
    assert ours == [f"rgd: cannot open LCM URL '{BAD_URL}': Couldn't create LCM"]


@pytest.mark.parametrize(
    "args, field",
    [
        (["netem", "--robot-url", GOOD_URL, "--controller-url", GOOD_URL, "--drop-state", "2"],
         "drop_state"),
        (["latency", "--duration", "2"], "duration_s"),
        (["soak", "--minutes", "-1"], "minutes"),
        (["demo", "wave", "--duration", "-1"], "duration_s"),
    ],
    ids=lambda a: a[0] if isinstance(a, list) else "",
)  # fmt: skip
def test_out_of_range_option_is_a_clear_error(args, field):
    """Nothing starts: the typed config refuses the value and names the field."""
    r = subprocess.run([*rgd_exe(), *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.startswith(f"rgd: invalid {args[0]} options") and field in r.stderr
