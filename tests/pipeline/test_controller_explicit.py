"""The control core with an explicit-reference student, in-process against ``G1Sim``: it is
conditioned on the explicit pipeline's 50 Hz reference rows (the row for the elapsed time),
and a fault preempts prompts still waiting so none starts after the reset."""

from __future__ import annotations

import numpy as np
import pytest

from policies.observation import CONTROL_HZ, REFERENCE_DIM
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode, token_slot
from rgd.daemon.prompts import Prompt
from sim.config import G1SimConfig
from sim.g1sim import G1Sim


class Recorder:
    """The real student, keeping the condition it was given."""

    def __init__(self, student):
        self.student, self.conds = student, []

    def act(self, history, cond, noise=None):
        self.conds.append(np.array(cond))
        return self.student.act(history, cond, noise)


class Events:
    def __init__(self):
        self.prompts: list[tuple[str, str, str]] = []

    def transition(self, old, new, reason):
        pass

    def prompt(self, kind, motion, reason, now):
        self.prompts.append((kind, motion.id, reason))


@pytest.fixture(scope="module")
def rig(explicit_artifacts):
    import torch

    from policies.artifact import load_artifact
    from rgd.daemon.pipeline import PromptPipeline

    torch.set_num_threads(1)
    art = load_artifact(explicit_artifacts)
    pipe = PromptPipeline(art, "explicit", "fast")
    idle, _ = pipe.run("stand still", 1.0, 0)
    wave, stages = pipe.run("wave your right hand", 1.0, 1)
    return art, idle, wave, stages


def _controller(art):
    sim = G1Sim(G1SimConfig(gantry=True, latency_ms=(20.0, 20.0)))
    spec = ControlSpec.from_manifest(art.manifest)
    student, events = Recorder(art.student), Events()
    cfg = ServeConfig(stand_min_s=0.2, stand_settle_s=0.0, pipeline="explicit")
    return sim, Controller(student, spec, cfg, sim, events), student, events


def _run(sim, ctrl, seconds: float, until=None) -> None:
    for _ in range(round(seconds * CONTROL_HZ)):
        ctrl.tick(sim.time)
        sim.run(1.0 / CONTROL_HZ)
        if until is not None and until():
            return


def test_explicit_student_follows_the_reference_rows(rig):
    art, idle, wave, stages = rig
    sim, ctrl, student, events = _controller(art)
    assert (ctrl.spec.token_hz, ctrl.spec.latent_dim) == (CONTROL_HZ, REFERENCE_DIM)
    ctrl.on_tokens(None, idle, True, sim.time)
    _run(sim, ctrl, 3.0, until=lambda: ctrl.mode == Mode.IDLE)
    assert ctrl.mode == Mode.IDLE
    p = Prompt("p1", "wave your right hand", 1.0, 0, sim.time)
    ctrl.on_tokens(p, wave, False, sim.time, first_token_ms=5.0, stages=stages)
    ctrl.on_tokens(p, np.zeros((0, REFERENCE_DIM), np.float32), True, sim.time, stages=stages)
    assert ctrl.mode == Mode.EXECUTE and ctrl.motion.stages_first == stages
    t0, n0 = ctrl.motion.start, len(student.conds)
    # the motion, then the settle phase (the student on the idle rows until the robot is still)
    _run(
        sim,
        ctrl,
        len(wave) / CONTROL_HZ + ctrl.cfg.settle_max_s + 0.2,
        until=lambda: ctrl.mode == Mode.IDLE,
    )
    assert ("started", "p1", "") in events.prompts and ("finished", "p1", "") in events.prompts
    assert ctrl.mode == Mode.IDLE, ctrl.fault_reason
    seen = np.array(student.conds[n0 : n0 + len(wave)])
    # tick k of the motion got the row of the elapsed time (the daemon's token_slot at 50 Hz)
    for k in range(len(wave)):
        np.testing.assert_array_equal(seen[k], wave[token_slot(k / CONTROL_HZ, 50.0, len(wave))])
    assert t0 is not None and ctrl.motion is None


def test_a_fault_preempts_waiting_prompts_so_none_starts_after_reset(rig):
    art, idle, wave, _ = rig
    sim, ctrl, student, events = _controller(art)
    ctrl.on_tokens(None, idle, True, sim.time)
    _run(sim, ctrl, 0.1)
    assert ctrl.mode == Mode.STAND
    p = Prompt("p2", "wave your right hand", 1.0, 0, sim.time)
    ctrl.on_tokens(p, wave, True, sim.time)  # ready, but the robot is still standing up
    assert "p2" in ctrl.pending
    ctrl.estop("test", sim.time)
    assert ctrl.mode == Mode.DAMP and ("preempted", "p2", "fault: e-stop (test)") in events.prompts
    assert ctrl.pending == {}
    ctrl.reset(sim.time)
    _run(sim, ctrl, 4.0, until=lambda: ctrl.mode == Mode.IDLE)
    _run(sim, ctrl, 0.2)
    assert ctrl.mode == Mode.IDLE and not any(k == "started" for k, _, _ in events.prompts)
