"""rgd's types for LCM's Java tools (``rgd spy``): messages encoded by the Python code are
found by fingerprint on the class path and decoded field for field, as lcm-spy does."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import lcm_types as T
from rgd.lcm_java import JavaToolsError, build_types_jar, spy_classpath, spy_command
from tests.conftest import rgd_exe
from tests.test_lcm_types import SOURCES, _random_fill

DECODER = Path(__file__).parent / "java" / "DecodeWithSpyTypes.java"
needs_jdk = pytest.mark.skipif(
    not (shutil.which("javac") and shutil.which("jar") and shutil.which("java")),
    reason="LCM's Java tools need a JDK (javac, jar, java)",
)


def _flat(v) -> list:
    if isinstance(v, (list, tuple)):
        return [x for item in v for x in _flat(item)]
    return [v]


def _same(py, text: str) -> bool:
    if isinstance(py, bool):
        return text == str(py).lower()
    if isinstance(py, float):
        return float(text) == py
    if isinstance(py, int):
        return int(text) == py
    # LCM's Java decoder reads a string's bytes as Latin-1 (lcm-spy shows UTF-8 that way)
    return text.encode("latin-1").decode("utf-8") == py


@pytest.fixture(scope="module")
def types_jar(tmp_path_factory) -> Path:
    return build_types_jar(tmp_path_factory.mktemp("jar") / "types.jar")


@needs_jdk
def test_every_message_decodes_in_java_by_fingerprint(types_jar, tmp_path):
    rng = np.random.default_rng(3)
    msgs = [_random_fill(getattr(T, p.stem)(), rng) for p in SOURCES]
    files = []
    for m in msgs:
        files.append(tmp_path / f"{type(m).__name__}.bin")
        files[-1].write_bytes(m.encode())
    cp = ":".join(map(str, [*spy_classpath(), types_jar]))  # what lcm-spy runs with
    r = subprocess.run(["java", "-cp", cp, str(DECODER), *map(str, files)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith(("lcm_types.", "UNKNOWN"))]
    assert len(lines) == len(msgs), r.stdout
    for m, line in zip(msgs, lines, strict=True):
        name, *fields = line.split("\t")
        assert name == f"lcm_types.{type(m).__name__}", line
        java = dict(f.split("=", 1) for f in fields)
        assert set(java) == set(m.__slots__)
        for field in m.__slots__:
            py = _flat(getattr(m, field))
            text = java[field].split(",") if len(py) != 1 else [java[field]]
            assert len(text) == len(py) and all(map(_same, py, text)), (type(m), field)


@needs_jdk
def test_jar_is_cached_by_the_sources(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    first = build_types_jar()
    stamp = first.stat().st_mtime_ns
    assert build_types_jar() == first and first.stat().st_mtime_ns == stamp
    assert first.parent == tmp_path / "rgd" / "lcm-java"


def test_spy_without_display_says_why(monkeypatch, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(JavaToolsError, match="no DISPLAY"):
        spy_command("udpm://239.255.76.67:7667?ttl=0", tmp_path / "x.jar")


def test_spy_command_puts_types_first_on_the_classpath(monkeypatch, tmp_path):
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setenv("CLASSPATH", "/opt/mine.jar")
    argv, env = spy_command("udpm://239.255.76.67:7667?ttl=0", tmp_path / "t.jar")
    assert argv[0].endswith("lcm-spy") and argv[1] == "--lcm-url=udpm://239.255.76.67:7667?ttl=0"
    assert env["CLASSPATH"] == f"{tmp_path / 't.jar'}:/opt/mine.jar"


@needs_jdk
def test_cli_prints_the_classpath(tmp_path):
    env = {"XDG_CACHE_HOME": str(tmp_path), "PATH": shutil.os.environ["PATH"]}
    r = subprocess.run([*rgd_exe(), "spy", "--print-classpath"], capture_output=True,
                       text=True, timeout=120, env=env)  # fmt: skip
    assert r.returncode == 0, r.stderr
    jar = Path(r.stdout.strip())
    assert jar.is_file() and jar.parent == tmp_path / "rgd" / "lcm-java"
