"""Run ``rgd serve --sim`` as a child process and talk to it: used by ``rgd demo``,
``rgd latency``, ``rgd soak`` and the end-to-end tests."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rgd.daemon.client import Client, NoDaemon
from rgd.procutil import die_with_parent
from rgd.protocol import DEFAULT_LCM_URL


class DaemonProcess:
    """``with DaemonProcess(artifacts) as d: d.wait_state("IDLE"); d.client.send_prompt(..)``."""

    def __init__(
        self,
        artifacts: str,
        lcm_url: str = DEFAULT_LCM_URL,
        log_dir: str | Path | None = None,
        extra: tuple[str, ...] = (),
        sim_args: tuple[str, ...] = (),
        sim: bool = True,
    ):
        self.artifacts = artifacts
        self.url = lcm_url
        self._tmp = None if log_dir else tempfile.TemporaryDirectory(prefix="rgd-session-")
        self.log_dir = Path(log_dir or self._tmp.name)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        args = [
            sys.executable,
            "-m",
            "rgd.cli",
            "serve",
            "--artifacts",
            artifacts,
            "--lcm-url",
            lcm_url,
            "--log-dir",
            str(self.log_dir),
            *extra,
        ]
        if sim:
            args.append("--sim")
        for a in sim_args:
            args += ["--sim-arg", a]
        self.args = args
        self.proc: subprocess.Popen | None = None
        self.client = Client(lcm_url)
        self.returncode: int | None = None
        self.stderr = ""

    def _drain_stderr(self) -> None:
        for line in self.proc.stderr:
            self._err.append(line)

    def __enter__(self) -> DaemonProcess:
        self.proc = subprocess.Popen(
            self.args,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,  # a terminal's Ctrl-C reaches us; we stop it in order
            preexec_fn=die_with_parent,  # and a killed `rgd demo` does not leave it running
        )
        self._err: list[str] = []
        self._reader = threading.Thread(target=self._drain_stderr, daemon=True)
        self._reader.start()  # a daemon must never block on a full stderr pipe
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait_state(self, name: str, timeout: float = 60.0) -> None:
        """Block until the daemon reports ``name`` (raises with the daemon's stderr if not).
        DAMP latches until a reset, so waiting for another state gives up there at once."""

        def settled() -> bool:
            now = self.client.statuses[-1].state_name if self.client.statuses else None
            return now == name or now == "DAMP"

        self.client.spin_until(settled, timeout)
        if not (self.client.statuses and self.client.statuses[-1].state_name == name):
            if self.proc.poll() is not None:
                self._reader.join(timeout=5)
                err = "".join(self._err)
                raise RuntimeError(f"rgd serve exited ({self.proc.returncode}): {err[-2000:]}")
            last = self.client.statuses[-1] if self.client.statuses else None
            if last is None:
                raise NoDaemon(self.url)
            raise TimeoutError(
                f"daemon in {last.state_name} (fault: {last.fault_reason or '-'}), not {name}"
            )

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int:
        if self.proc is None or self.returncode is not None:
            return self.returncode or 0
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)  # the daemon and anything it left
            self.proc.wait(timeout=5)
        self._reader.join(timeout=5)
        self.stderr = "".join(self._err)
        self.returncode = self.proc.returncode
        return self.returncode

    def log_file(self) -> Path:
        logs = sorted(self.log_dir.glob("rgd-*.lcmlog"))
        if not logs:
            raise FileNotFoundError(f"no session log in {self.log_dir}")
        return logs[-1]

    def summary(self) -> dict:
        return json.loads((self.log_dir / "serve_summary.json").read_text())

    def sim_summary(self) -> dict:
        p = self.log_dir / "sim_summary.json"
        text = p.read_text().strip() if p.exists() else ""
        return json.loads(text.splitlines()[-1]) if text else {}


def wait_prompt_end(client: Client, pid: str, timeout: float) -> list:
    """All events of ``pid`` once it is rejected, finished or preempted."""
    end = time.monotonic() + timeout
    names = {1, 3, 4}  # rejected, finished, preempted
    while time.monotonic() < end:
        evs = client.prompt_events(pid)
        if any(e.kind in names for e in evs):
            return evs
        client.lc.handle_timeout(50)
    return client.prompt_events(pid)
