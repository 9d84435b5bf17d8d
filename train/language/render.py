"""MP4 gallery of generated motions: matplotlib stick figures of the decoded human skeleton,
ground truth and generated side by side."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.human_skeleton import KINEMATIC_CHAIN

COLORS = ("tab:red", "tab:blue", "black", "tab:red", "tab:blue")  # r leg, l leg, spine, arms


def _draw(ax, joints: np.ndarray, title: str) -> None:
    ax.cla()
    root = joints[0]
    for chain, col in zip(KINEMATIC_CHAIN, COLORS, strict=True):
        p = joints[list(chain)]
        ax.plot(p[:, 0], p[:, 2], p[:, 1], color=col, lw=2)  # y up -> matplotlib z up
    ax.set_xlim(root[0] - 1, root[0] + 1)
    ax.set_ylim(root[2] - 1, root[2] + 1)
    ax.set_zlim(0, 2)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=15, azim=-60)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    ax.set_title(title, fontsize=9)


def render_pair(
    gt: np.ndarray, gen: np.ndarray, caption: str, path: str | Path, fps: float = 20.0
) -> Path:
    """Write ``path`` (MP4): ground truth (left) and generated (right) joints (T, 22, 3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.render import VideoWriter

    fig = plt.figure(figsize=(8, 4.5), dpi=80)  # 640 x 360 px
    axes = [fig.add_subplot(1, 2, k + 1, projection="3d") for k in range(2)]
    fig.suptitle(caption[:90], fontsize=10)
    n = max(len(gt), len(gen))
    with VideoWriter(path, fps=fps) as vw:
        for t in range(n):
            _draw(axes[0], gt[min(t, len(gt) - 1)], "ground truth")
            _draw(axes[1], gen[min(t, len(gen) - 1)], "generated")
            fig.canvas.draw()
            vw.add(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    return Path(path)
