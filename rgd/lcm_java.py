"""rgd's LCM types for LCM's Java tools (``lcm-spy``, ``lcm-logplayer-gui``).

Those tools decode a message by finding, on the Java class path, the class whose
fingerprint opens it. This module compiles ``lcm_types/*.lcm`` to that class path: the
Java code from ``lcm-gen -j`` (the same generator as the Python code), compiled against the
``lcm.jar`` of the ``lcm`` wheel, into one jar cached by the sources' hash, so a changed
message definition gives a new jar and an unchanged one is built once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import lcm_types

JDK_HINT = "LCM's Java tools need a JDK (Debian: apt-get install default-jdk-headless)"


class JavaToolsError(RuntimeError):
    """What is missing to build or run the Java tools, in one line."""


def _lcm_prefix() -> Path:
    """Where the ``lcm`` wheel installs its ``bin/`` and ``share/`` (site-packages)."""
    import lcm

    return Path(lcm.__file__).resolve().parent.parent


def lcm_share() -> Path:
    """The ``share/java`` folder of the ``lcm`` wheel (``lcm.jar``, lcm-spy's jars)."""
    share = _lcm_prefix() / "share" / "java"
    if not (share / "lcm.jar").is_file():
        raise JavaToolsError(f"lcm.jar not found under {share}: is the lcm wheel installed?")
    return share


def spy_classpath() -> list[Path]:
    """The jars ``lcm-spy`` runs with (``lcm.jar``, its chart and UI libraries)."""
    share = lcm_share()
    names = ("lcm.jar", "jchart2d-3.2.2.jar", "xmlgraphics-commons-1.3.1.jar", "jide-oss-2.9.7.jar")
    return [share / n for n in names if (share / n).is_file()]


def lcm_tool(name: str) -> str:
    """The path of one of the ``lcm`` wheel's tools (``lcm-gen``, ``lcm-spy``, ...)."""
    exe = _lcm_prefix() / "bin" / name
    if exe.is_file():
        return str(exe)
    found = shutil.which(name)
    if not found:
        raise JavaToolsError(f"{name} not found (it ships in the lcm wheel)")
    return found


def sources() -> list[Path]:
    return sorted(Path(lcm_types.__file__).parent.glob("*.lcm"))


def sources_hash() -> str:
    h = hashlib.sha256()
    for p in sources():
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rgd" / "lcm-java"


def _jdk_tool(name: str) -> str:
    exe = shutil.which(name)
    if not exe:
        raise JavaToolsError(f"{name} not found: {JDK_HINT}")
    return exe


def _run(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise JavaToolsError(f"{what} failed ({r.returncode}): {(r.stderr or r.stdout).strip()}")


def build_types_jar(out: Path | None = None, force: bool = False) -> Path:
    """The jar of rgd's message classes (``lcm_types.*``), built if it is not cached."""
    out = out or cache_dir() / f"rgd_lcm_types-{sources_hash()}.jar"
    if out.is_file() and not force:
        return out
    javac, jar = _jdk_tool("javac"), _jdk_tool("jar")
    lcm_jar = lcm_share() / "lcm.jar"
    with tempfile.TemporaryDirectory(prefix="rgd-lcm-java-") as tmp:
        src, classes = Path(tmp) / "src", Path(tmp) / "classes"
        gen = [lcm_tool("lcm-gen"), "-j", "--jpath", str(src), *map(str, sources())]
        _run(gen, "lcm-gen -j")
        java = sorted(str(p) for p in src.rglob("*.java"))
        _run([javac, "-nowarn", "-cp", str(lcm_jar), "-d", str(classes), *java], "javac")
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_suffix(".jar.part")
        _run([jar, "cf", str(part), "-C", str(classes), "."], "jar")
        part.replace(out)  # atomic: a concurrent reader never sees half a jar
    return out


def tool_classpath(types_jar: Path) -> str:
    """``CLASSPATH`` for the Java tools: rgd's types and what the user already had."""
    extra = os.environ.get("CLASSPATH")
    return f"{types_jar}{os.pathsep}{extra}" if extra else str(types_jar)


def spy_command(lcm_url: str, types_jar: Path) -> tuple[list[str], dict[str, str]]:
    """``lcm-spy`` on ``lcm_url`` with rgd's types on its class path: argv and env."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise JavaToolsError(
            "lcm-spy opens a window and no DISPLAY is set (ssh -X, or run it where there is "
            "a screen; rgd spy --print-classpath gives the CLASSPATH for any LCM Java tool)"
        )
    env = dict(os.environ, CLASSPATH=tool_classpath(types_jar))
    return [lcm_tool("lcm-spy"), f"--lcm-url={lcm_url}"], env
