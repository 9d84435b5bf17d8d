"""Shared fixtures. The whole test session runs in a private network namespace (when the
kernel permits one), so multi-process LCM tests never send traffic beyond this machine."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rgd.netns import NetnsUnavailable, enter_private_netns

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"

_NETNS_ERROR: str | None = None
pytest_plugins = ["tests.realtime_gate"]


def pytest_configure(config):
    global _NETNS_ERROR
    try:
        enter_private_netns()
    except NetnsUnavailable as e:
        _NETNS_ERROR = str(e)


@pytest.fixture(scope="session")
def lcm_netns():
    """Skip (with the reason) where a private network namespace cannot be made."""
    if _NETNS_ERROR is not None:
        pytest.skip(f"LCM multi-process tests need a private network namespace: {_NETNS_ERROR}")
    return LCM_URL


@pytest.fixture
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} not present (project shared material)")
    return SHARED


class Proc:
    """A child process (e.g. ``rgd sim``) stopped at teardown."""

    def __init__(self, args: list[str], **kw):
        self.args = args
        self.p = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
        )

    def stop(self, sig: int = 15, timeout: float = 10.0) -> tuple[int, str, str]:
        if self.p.poll() is None:
            self.p.send_signal(sig)
        try:
            out, err = self.p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            out, err = self.p.communicate()
        return self.p.returncode, out, err


@pytest.fixture
def spawn():
    procs: list[Proc] = []

    def _spawn(*args: str, **kw) -> Proc:
        pr = Proc([*args], **kw)
        procs.append(pr)
        return pr

    yield _spawn
    for pr in procs:
        pr.stop()


def rgd_exe() -> list[str]:
    """Run the CLI with the test interpreter (works without the console script on PATH)."""
    return [sys.executable, "-m", "rgd.cli"]


def wait_for(pred, timeout: float, step: float = 0.01):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return pred()


os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def random_artifacts(tmp_path_factory) -> str:
    """Untrained artifacts written by the real export code (``rgd export --random``)."""
    from policies.export import export_random

    out = tmp_path_factory.mktemp("artifacts") / "random"
    export_random(out, seed=0, name="random")
    return str(out)
