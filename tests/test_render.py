"""Offscreen rendering (EGL on a headless machine) to PNG and MP4."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np

from sim.g1sim import G1Sim
from sim.render import Renderer, VideoWriter, write_png


def test_png_and_mp4(tmp_path):
    sim = G1Sim()
    with Renderer(sim.model, width=320, height=240) as r:
        img = r.frame(sim.data)
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        assert img.std() > 10  # a scene, not a blank frame
        write_png(tmp_path / "g1.png", img)
        with VideoWriter(tmp_path / "g1.mp4", fps=25) as v:
            for _ in range(10):
                sim.run(0.04)
                v.add(r.frame(sim.data))
    assert iio.imread(tmp_path / "g1.png").shape == (240, 320, 3)
    frames = list(iio.imiter(tmp_path / "g1.mp4"))
    assert len(frames) == 10 and frames[0].shape[:2] == (240, 320)


def test_frame_strip_takes_evenly_spaced_frames_side_by_side(tmp_path):
    from sim.render import frame_strip

    with VideoWriter(tmp_path / "levels.mp4", fps=25) as v:
        for k in range(20):  # frame k is a flat grey of level 10 k
            v.add(np.full((48, 64, 3), 10 * k, np.uint8))
    out = frame_strip(tmp_path / "levels.mp4", tmp_path / "strip.png", n=4, height=48)
    strip = iio.imread(out)
    assert strip.shape == (48, 4 * 64, 3)
    tiles = [strip[:, i * 64 : (i + 1) * 64].mean() for i in range(4)]
    np.testing.assert_allclose(tiles, [0, 60, 130, 190], atol=4)  # frames 0, 6, 13, 19
