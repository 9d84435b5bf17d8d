"""The shipped ``artifacts/default``: it loads (manifest checked against the robot facts), is
trained (no placeholder part), and on the real G1 model on the floor the daemon's control
core stands the robot up, runs a prompt through the artifact's own generator, and the robot
is still standing after the motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from policies.observation import CONTROL_HZ
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from rgd.daemon.prompts import Prompt
from sim.config import G1SimConfig
from sim.g1sim import G1Sim

DEFAULT = Path(__file__).resolve().parents[2] / "artifacts" / "default"


class Events:
    def __init__(self):
        self.prompts: list[tuple[str, str]] = []

    def transition(self, old, new, reason):
        pass

    def prompt(self, kind, motion, reason, now):
        self.prompts.append((kind, motion.id))


@pytest.fixture(scope="module")
def shipped():
    import torch

    from policies.artifact import load_artifact
    from policies.manifest import untrained_parts
    from rgd.daemon.pipeline import PromptPipeline

    torch.set_num_threads(1)
    art = load_artifact(DEFAULT)
    assert untrained_parts(art.manifest) == [], "artifacts/default must be trained"
    return art, PromptPipeline(art, "latent", "fast")


def _run(sim: G1Sim, ctrl: Controller, seconds: float) -> float:
    low = np.inf
    for _ in range(round(seconds * CONTROL_HZ)):
        ctrl.tick(sim.time)
        sim.run(1.0 / CONTROL_HZ)
        low = min(low, float(sim.data.qpos[2]))
    return low


def test_the_shipped_student_waves_and_is_still_standing_after(shipped):
    art, pipe = shipped
    sim = G1Sim(G1SimConfig(latency_ms=(18.0, 30.0), seed=0))
    events = Events()
    spec = ControlSpec.from_manifest(art.manifest)
    ctrl = Controller(art.student, spec, ServeConfig(), sim, events)
    ctrl.on_tokens(None, pipe.run("stand still", 4.0, 0)[0], True, sim.time)
    _run(sim, ctrl, 3.0)
    assert ctrl.mode == Mode.IDLE, ctrl.fault_reason
    tokens, _ = pipe.run("wave your right hand", 4.0, 1)
    ctrl.on_tokens(Prompt("w", "wave your right hand", 4.0, 0, sim.time), tokens, True, sim.time)
    low = _run(sim, ctrl, 4.0 + 6.0)  # the motion, then 6 s of IDLE
    assert ("finished", "w") in events.prompts
    assert ctrl.mode == Mode.IDLE and low > 0.65, (ctrl.fault_reason, low)
