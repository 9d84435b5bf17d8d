"""The daemon's observation builder reproduces, value for value, the observation the training
side computes from the same recorded G1Sim states (and the LCM wire changes nothing)."""

from __future__ import annotations

import numpy as np

from policies.artifact import load_artifact
from policies.observation import HISTORY_DIM
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from rgd.lcm_codec import decode, encode
from rgd.robot import LowState
from sim.config import G1SimConfig
from sim.g1sim import G1Sim
from train.envs.observations import BatchHistory, proprio_batch


class Recorder:
    """Passes through to the real student and keeps what it was given and returned."""

    def __init__(self, student):
        self.student, self.inputs, self.outputs = student, [], []

    def act(self, history, latent, noise=None):
        a = self.student.act(history, latent, noise)
        self.inputs.append(history.copy())
        self.outputs.append(a.copy())
        return a


class WireSim:
    """G1Sim whose state reaches the controller through the LCM codec, as over the network."""

    def __init__(self, sim: G1Sim):
        self.sim, self.states = sim, []

    def read_state(self) -> LowState:
        st = decode(encode(self.sim.read_state()), LowState)
        st.rx_time = self.sim.time
        self.states.append(st)
        return st

    def send(self, cmd) -> None:
        self.sim.send(cmd)


class Events:
    def transition(self, old, new, reason):
        pass

    def prompt(self, kind, motion, reason, now):
        pass


def test_daemon_observation_equals_training_observation(random_artifacts):
    art = load_artifact(random_artifacts, load_generator=False)
    sim = G1Sim(G1SimConfig(gantry=True, latency_ms=(20.0, 20.0)))
    robot = WireSim(sim)
    student = Recorder(art.student)
    cfg = ServeConfig(stand_min_s=0.2, stand_settle_s=0.0, idle_control="policy")
    ctrl = Controller(student, ControlSpec.from_manifest(art.manifest), cfg, robot, Events())
    rng = np.random.default_rng(0)
    ctrl.on_tokens(None, rng.normal(size=(20, 64)).astype(np.float32), True, 0.0)
    idle_states = []
    for _ in range(150):
        ctrl.tick(sim.time)
        if ctrl.mode == Mode.IDLE and student.inputs and len(student.inputs) > len(idle_states):
            idle_states.append(robot.states[-1])
        sim.run(0.02)
    assert ctrl.mode == Mode.IDLE and len(student.inputs) > 50
    # the training side: the same states, batched proprio + history, the same last actions
    hist = BatchHistory(1)
    last = np.zeros((1, 23), np.float32)
    for st, seen, act in zip(idle_states, student.inputs, student.outputs, strict=True):
        step = proprio_batch(
            st.q[None],
            st.dq[None],
            last,
            st.imu_gyro[None],
            st.imu_quat[None],
            np.array([ctrl.yaw_ref]),
        )
        hist.push(step)
        flat = hist.flat()[0]
        assert flat.shape == (HISTORY_DIM,)
        np.testing.assert_array_equal(flat, seen)
        last = act[None]


def test_wire_roundtrip_is_exact():
    sim = G1Sim()
    sim.run(0.5)
    st = sim.read_state()
    back = decode(encode(st), LowState)
    for name in ("q", "dq", "tau_est", "imu_quat", "imu_gyro", "imu_accel", "foot_force"):
        np.testing.assert_array_equal(getattr(back, name), getattr(st, name))
