"""The check ``rgd serve`` makes before it starts anything: is another controller already
commanding the robot? (In-process, on LCM in the private netns.)"""

from __future__ import annotations

import threading
import time

import pytest

import lcm_types as T
from rgd import protocol
from rgd.daemon import server
from rgd.daemon.config import ServeConfig
from rgd.daemon.link import commanding_controller
from tests.lcm_helpers import Peer

pytestmark = pytest.mark.lcm


class Commander:
    """Publishes lowcmd (or raw bytes) at 50 Hz from a thread, as a running controller does."""

    def __init__(self, url: str, payload: bytes):
        self.peer, self.payload = Peer(url, ()), payload
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            self.peer.publish(protocol.LOWCMD, self.payload)

    def __enter__(self) -> Commander:
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._t.join()
        self.peer.close()


def lowcmd(source_id: int) -> bytes:
    m = T.lowcmd_t()
    m.source_id = source_id
    return m.encode()


def test_quiet_wire_has_no_controller(lcm_netns):
    t0 = time.monotonic()
    assert commanding_controller(lcm_netns, 0.2) is None
    assert time.monotonic() - t0 >= 0.2  # it listened the whole window


def test_running_controller_is_named(lcm_netns):
    with Commander(lcm_netns, lowcmd(0xABC123)):
        assert commanding_controller(lcm_netns, 1.0) == 0xABC123


def test_undecodable_commands_are_not_a_controller(lcm_netns):
    with Commander(lcm_netns, b"\x00garbage"):
        assert commanding_controller(lcm_netns, 0.2) is None


def test_serve_refuses_before_the_daemon_exists(lcm_netns, random_artifacts, capsys, monkeypatch):
    """Refused with exit 1 and the other's id before the Daemon (its torch, threads and sim
    child) is made."""

    def no_daemon(cfg):
        raise AssertionError("the Daemon was made beside another controller")

    monkeypatch.setattr(server, "Daemon", no_daemon)
    cfg = ServeConfig(sim=True, artifacts=random_artifacts, lcm_url=lcm_netns)
    with Commander(lcm_netns, lowcmd(0xBEEF)):
        code = server.run_serve(cfg)
    assert code == 1
    assert "another controller (source beef)" in capsys.readouterr().err


def test_bad_lcm_url_refused_in_one_line(random_artifacts, capsys):
    cfg = ServeConfig(artifacts=random_artifacts, lcm_url="udpm://999.1.1.1:7667")
    assert server.run_serve(cfg) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot open LCM URL 'udpm://999.1.1.1:7667'" in err[0]
