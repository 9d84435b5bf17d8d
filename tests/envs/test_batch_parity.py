"""``G1SimBatch`` is ``G1Sim``: same commands and latency draws give the same trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from rgd.robot import LowCmd
from sim.batch import G1SimBatch, PDCommand
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.g1sim import G1Sim


def _targets(k: int, phase: float = 0.0) -> np.ndarray:
    return G1.home_q + 0.15 * np.sin(0.2 * k + phase + np.arange(G1.num_joints))


def _drive(sims: list[G1Sim], batch: G1SimBatch, steps: int) -> np.ndarray:
    """50 Hz commands with per-command latency, a push, randomized gains and friction;
    returns the largest qpos difference seen at any control step."""
    for i, s in enumerate(sims):
        s.set_kp_scale(0.8 + 0.1 * i)
        batch.set_kp_scale(i, 0.8 + 0.1 * i)
        s.set_friction(0.6 + 0.5 * i)
        batch.set_friction(i, 0.6 + 0.5 * i)
    worst = 0.0
    for k in range(steps):
        for i, s in enumerate(sims):
            q = _targets(k, i)
            if k == 40:
                s.push(np.array([0.5, -0.3, 0.0]))
                batch.push(i, np.array([0.5, -0.3, 0.0]))
            s.send(LowCmd.position(q, seq=k + 1, source_id=1))
            batch.submit(i, PDCommand(q, G1.kp, G1.kd))
        for s in sims:
            for _ in range(10):
                s.step()
        batch.step(10)
        for i, s in enumerate(sims):
            worst = max(worst, float(np.abs(s.data.qpos - batch.datas[i].qpos).max()))
    return worst


def test_single_env_matches_g1sim_exactly():
    cfg = G1SimConfig(latency_ms=(20.0, 40.0), seed=5)
    batch = G1SimBatch(1, cfg, nthread=1)
    assert _drive([G1Sim(cfg)], batch, 120) <= 1e-9
    assert batch.links[0].applied > 100


def test_threaded_envs_each_match_their_g1sim():
    n = 3
    cfg = G1SimConfig(latency_ms=(20.0, 40.0), seed=11)
    sims = [G1Sim(G1SimConfig(latency_ms=(20.0, 40.0), seed=11 + i)) for i in range(n)]
    batch = G1SimBatch(n, cfg, nthread=2)
    try:
        assert _drive(sims, batch, 60) <= 1e-9
    finally:
        batch.close()


def test_start_mode_and_motor_timeout_match():
    """Before any command: the stand hold; after commands stop: damping, as G1Sim."""
    cfg = G1SimConfig(latency_ms=(25.0, 25.0))
    sim, batch = G1Sim(cfg), G1SimBatch(1, cfg, nthread=1)
    for _ in range(50):
        sim.step()
    batch.step(50)
    sim.send(LowCmd.position(G1.home_q, seq=1, source_id=1))
    batch.submit(0, PDCommand(G1.home_q.copy(), G1.kp, G1.kd))
    for _ in range(200):  # 0.4 s: the 0.1 s motor timeout fires
        sim.step()
    batch.step(200)
    assert int(sim.motor_mode) == batch.motor_mode[0]
    assert np.abs(sim.data.qpos - batch.datas[0].qpos).max() <= 1e-9


def test_state_dict_continues_identically():
    cfg = G1SimConfig(latency_ms=(20.0, 40.0), seed=2)
    a, b = G1SimBatch(2, cfg, nthread=1), G1SimBatch(2, cfg, nthread=1)
    for k in range(10):
        for i in range(2):
            a.submit(i, PDCommand(_targets(k, i), G1.kp, G1.kd))
        a.step(10)
    b.load_state_dict(a.state_dict())
    for k in range(10, 30):
        for s in (a, b):
            for i in range(2):
                s.submit(i, PDCommand(_targets(k, i), G1.kp, G1.kd))
            s.step(10)
    for i in range(2):
        np.testing.assert_array_equal(a.datas[i].qpos, b.datas[i].qpos)


def test_gantry_is_refused():
    with pytest.raises(ValueError, match="gantry"):
        G1SimBatch(1, G1SimConfig(gantry=True))
