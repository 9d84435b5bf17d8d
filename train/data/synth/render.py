"""Stick-figure pictures of a motion (matplotlib), to look at what a generator made."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.human_skeleton import KINEMATIC_CHAIN


def render_strip(joints: np.ndarray, path: str | Path, title: str = "", panels: int = 8) -> Path:
    """Side (x-right = +Z forward, up = Y) and top views of ``panels`` frames, plus the foot
    heights over time, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = np.linspace(0, len(joints) - 1, panels).astype(int)
    fig, axes = plt.subplots(3, panels, figsize=(2.0 * panels, 7.5))
    colors = (
        "tab:red",
        "tab:blue",
        "black",
        "tab:red",
        "tab:blue",
    )  # right, left, spine, r arm, l arm
    for col, i in enumerate(idx):
        j = joints[i]
        for row, (a, b) in enumerate(((2, 1), (0, 2))):  # front view (z, y)... see below
            ax = axes[row, col]
            for chain, c in zip(KINEMATIC_CHAIN, colors, strict=True):
                ax.plot(
                    j[list(chain), a if row == 0 else 0],
                    j[list(chain), b if row == 0 else 2],
                    color=c,
                    lw=1.5,
                )
            ax.set_aspect("equal")
            ax.set_title(f"f{i}" if row == 0 else "", fontsize=8)
            ax.tick_params(labelsize=6)
        axes[0, col].axhline(0, color="gray", lw=0.5)
        cz, cx = j[0, 2], j[0, 0]
        axes[0, col].set_xlim(cz - 1.0, cz + 1.0)
        axes[0, col].set_ylim(-0.05, 2.0)
        axes[1, col].set_xlim(cx - 1.0, cx + 1.0)
        axes[1, col].set_ylim(j[0, 2] - 1.0, j[0, 2] + 1.0)
    gs = axes[2, 0].get_gridspec()
    for ax in axes[2]:
        ax.remove()
    ax = fig.add_subplot(gs[2, :])
    for k, name in (
        (7, "l ankle"),
        (10, "l toe"),
        (8, "r ankle"),
        (11, "r toe"),
        (0, "pelvis"),
        (20, "l wrist"),
        (21, "r wrist"),
    ):
        ax.plot(joints[:, k, 1], label=name)
    ax.legend(fontsize=7, ncol=7)
    ax.set_xlabel("frame (20 fps)")
    ax.set_ylabel("height (m)")
    fig.suptitle(
        title + "   (top: side view, +Z right; middle: top view, x right, z up)", fontsize=9
    )
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=70)
    plt.close(fig)
    return p
