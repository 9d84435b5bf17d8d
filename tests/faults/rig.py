"""A test rig for the fault matrix: ``rgd sim``, optionally ``rgd netem`` between robot and
controller URLs, and ``rgd serve`` — each a real process, all on LCM in the private netns."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lcm_types as T
from rgd import protocol
from rgd.daemon.harness import DaemonProcess
from rgd.lcm_codec import try_decode
from rgd.machine_probe import MachineWitness
from tests.lcm_helpers import Peer
from tests.witness import only_machine_stalls, reach_idle

ROBOT_URL = "udpm://239.255.76.67:7667?ttl=0"
CTRL_URL = "udpm://239.255.76.67:7668?ttl=0"
TICK = 0.02
# untrained artifacts flail: the robot hangs on the sim's gantry (as a real one would)
SIM_ARGS = ("--gantry",)

RESULTS: list[dict] = []


def record(case: str, outcome: str, seconds: float | None = None, **detail) -> None:
    """One row of the fault matrix (written to $RGD_FAULT_REPORT at session end)."""
    RESULTS.append(
        {
            "case": case,
            "outcome": outcome,
            "seconds": None if seconds is None else round(seconds, 4),
            **detail,
        }
    )


def write_results() -> None:
    path = os.environ.get("RGD_FAULT_REPORT")
    if path and RESULTS:
        with open(path, "a") as f:
            for r in RESULTS:
                f.write(json.dumps(r) + "\n")


def rgd(*args: str) -> list[str]:
    return [sys.executable, "-m", "rgd.cli", *args]


class Rig:
    """sim [+ netem] + daemon. ``rig.robot`` watches the robot side of the wire."""

    def __init__(
        self,
        artifacts: str,
        sim_args: tuple[str, ...] = (),
        netem: tuple | None = None,
        log_dir: Path | None = None,
        serve_prefix: tuple[str, ...] = (),
        serve_args: tuple[str, ...] = (),
        machine: MachineWitness | None = None,
    ):
        self.artifacts = artifacts
        self.sim_args = (*SIM_ARGS, *sim_args)
        self.netem_args = netem
        self.ctrl_url = CTRL_URL if netem is not None else ROBOT_URL
        self.log_dir = log_dir
        self.serve_prefix = serve_prefix
        self.serve_args = serve_args
        self.sim: subprocess.Popen | None = None
        self.netem: subprocess.Popen | None = None
        self.daemon: DaemonProcess | None = None
        self.machine = machine
        self.startup_faults: list[tuple[float, float, T.status_t]] = []

    def start_sim(self) -> None:
        self.sim = subprocess.Popen(
            rgd("sim", "--lcm-url", ROBOT_URL, "--quiet", "--json", *self.sim_args),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def __enter__(self) -> Rig:
        try:
            return self._start()
        except BaseException:
            self.__exit__(None, None, None)
            raise

    def _start(self) -> Rig:
        self.robot = Peer(ROBOT_URL, (protocol.LOWSTATE, protocol.LOWCMD))
        self.start_sim()
        if self.netem_args is not None:
            self.netem = subprocess.Popen(
                rgd(
                    "netem",
                    "--robot-url",
                    ROBOT_URL,
                    "--controller-url",
                    CTRL_URL,
                    "--no-armed",
                    *self.netem_args,
                ),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        self.daemon = DaemonProcess(
            self.artifacts, self.ctrl_url, self.log_dir, extra=self.serve_args, sim=False
        )
        if self.serve_prefix:
            self.daemon.args = [*self.serve_prefix, *self.daemon.args]
        self.daemon.__enter__()
        self._wait_idle()
        if self.netem is not None:  # impairments start once the system is up
            self.netem.send_signal(signal.SIGUSR1)
        return self

    def _wait_idle(self) -> None:
        """Wait for IDLE; a fault on the way there under a witness lands in ``startup_faults``."""
        reach_idle(self.daemon, self.machine, self.startup_faults)

    def __exit__(self, *exc) -> None:
        if self.daemon is not None and self.daemon.proc is not None:
            self.daemon.stop()
        for p in (self.netem, self.sim):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.communicate(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
        if getattr(self, "robot", None) is not None:
            self.robot.close()

    @property
    def client(self):
        return self.daemon.client

    def status(self) -> T.status_t:
        return self.client.status()

    def wait_status(self, pred, timeout: float) -> T.status_t | None:
        """The first status satisfying ``pred`` within ``timeout`` s (or None)."""
        c = self.client
        c.drain()
        n = len(c.statuses)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            c.lc.handle_timeout(20)
            for s in c.statuses[n:]:
                if pred(s):
                    return s
            n = len(c.statuses)
        return None

    def _decoded(self, channel: str, cls) -> list[tuple[float, object]]:
        decoded = ((t, try_decode(cls, b)) for t, b in self.robot.messages(channel))
        return [(t, m) for t, m in decoded if m is not None]  # skips the fuzzer's garbage

    def lowstates(self) -> list[tuple[float, T.lowstate_t]]:
        return self._decoded(protocol.LOWSTATE, T.lowstate_t)

    def lowcmds(self) -> list[tuple[float, T.lowcmd_t]]:
        return self._decoded(protocol.LOWCMD, T.lowcmd_t)

    def first_damping_after(self, t: float) -> float | None:
        for _rx, c in self.lowcmds():
            if c.mode == T.lowcmd_t.MODE_DAMPING and c.utime / 1e6 >= t:
                return c.utime / 1e6
        return None


def only_a_machine_stall(s, machine: MachineWitness, t0: float, t1: float, rig: Rig) -> None:
    """A fault in [t0, t1] where none is expected, or one on the rig's way to IDLE, passes only
    as the safety layer's answer to a host freeze that the independent probes saw too
    (``rgd.machine_probe``)."""
    only_machine_stalls(machine, rig.startup_faults, s, t0, t1)
