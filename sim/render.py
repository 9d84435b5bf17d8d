"""Offscreen rendering of the G1 to PNG and MP4 (``MUJOCO_GL=egl`` on a headless machine).

Headless Linux needs Debian's ``libegl1 libgl1`` (Mesa); ``sim/__init__`` selects the EGL
backend when there is no display, before MuJoCo is first imported.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np


class Renderer:
    """Renders a model/data pair from the tracking camera (or a free camera).

    Headless machines render in software (Mesa llvmpipe), where the model's 4096² shadow map
    and 4x multisampling cost most of a frame: at 480x360 a frame took 113-119 ms with them
    and 44 ms with a 2048² map and no multisampling, which look alike at that size. The
    model's own settings are restored once the GL context exists.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        camera: str = "track",
        shadow_size: int = 2048,
        multisamples: int = 0,
    ):
        q = model.vis.quality
        kept = (q.shadowsize, q.offsamples)
        q.shadowsize, q.offsamples = min(shadow_size, kept[0]), multisamples
        try:
            self._r = mujoco.Renderer(model, height=height, width=width)
        except Exception as e:  # no GL context: say what to install
            raise RuntimeError(
                f"offscreen rendering unavailable ({e}); on Debian/Ubuntu install "
                "libegl1 libgl1 and set MUJOCO_GL=egl"
            ) from None
        finally:
            q.shadowsize, q.offsamples = kept
        self.camera = (
            camera if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) >= 0 else -1
        )

    def frame(self, data: mujoco.MjData) -> np.ndarray:
        self._r.update_scene(data, camera=self.camera)
        return self._r.render().copy()

    def close(self) -> None:
        self._r.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_png(path: str | Path, image: np.ndarray) -> Path:
    import imageio.v3 as iio

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(p, image)
    return p


class VideoWriter:
    """H.264 MP4 via imageio-ffmpeg (its ffmpeg binary ships in the wheel)."""

    def __init__(self, path: str | Path, fps: float = 30.0):
        import imageio.v2 as iio

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._w = iio.get_writer(
            self.path,
            fps=fps,
            codec="libx264",
            quality=7,
            macro_block_size=8,
            ffmpeg_log_level="error",
            pixelformat="yuv420p",
        )
        self.frames = 0

    def add(self, image: np.ndarray) -> None:
        self._w.append_data(image)
        self.frames += 1

    def close(self) -> Path:
        self._w.close()
        return self.path

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def frame_strip(video: str | Path, out: str | Path, n: int = 8, height: int = 240) -> Path:
    """``n`` frames of ``video``, evenly spaced from its first to its last, side by side in
    one PNG ``height`` pixels high: a run at a glance, where a video cannot be embedded."""
    import imageio.v3 as iio

    total = sum(1 for _ in iio.imiter(video))  # two passes: only the picked frames kept
    if not total:
        raise ValueError(f"{video}: no frames")
    want = [round(i * (total - 1) / max(1, n - 1)) for i in range(n)]
    kept = {i: f for i, f in enumerate(iio.imiter(video)) if i in want}
    picks = [kept[i] for i in want]
    step = max(1, round(picks[0].shape[0] / height))
    strip = np.concatenate([f[::step, ::step] for f in picks], axis=1)
    write_png(out, strip)
    return Path(out)
