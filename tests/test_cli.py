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
