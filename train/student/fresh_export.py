"""Export a finished run in a fresh interpreter when the scripted sources changed under it.

``torch.jit.script`` compiles a class from the source file on disk, read at the line
numbers Python recorded when it imported the class. A run trains for most of an hour; if
``policies/`` is edited meanwhile, the in-process export reads the new file at the old line
numbers: it fails, or, where the lines happen to still parse, compiles code the run never
had. A fresh interpreter imports and reads the same (new) source, so it is consistent.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import policies
from policies.export import ExportError

Stamps = dict[str, tuple[int, int]]


def policy_source_stamps() -> Stamps:
    """(mtime in ns, size) of each module of ``policies/``, the code TorchScript compiles."""
    root = Path(policies.__file__).parent
    stats = {p.name: p.stat() for p in sorted(root.glob("*.py"))}
    return {name: (st.st_mtime_ns, st.st_size) for name, st in stats.items()}


def changed_sources(before: Stamps) -> list[str]:
    """The ``policies/`` modules added, removed or edited since ``before`` was taken."""
    now = policy_source_stamps()
    return sorted(n for n in before.keys() | now.keys() if before.get(n) != now.get(n))


def export_in_fresh_process(run_dir: Path) -> Path:
    """``rgd train export-student --run RUN`` in a new interpreter; returns ``RUN/artifact``."""
    cmd = [sys.executable, "-m", "rgd.cli", "train", "export-student", "--run", str(run_dir)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise ExportError(
            f"export of {run_dir} in a fresh process failed (rc {done.returncode}); "
            f"student.pt is kept; retry with: rgd train export-student --run {run_dir}\n"
            f"{done.stderr[-2000:]}"
        )
    return run_dir / "artifact"
