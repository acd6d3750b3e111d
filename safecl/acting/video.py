"""Headless videos of episodes: frames from MuJoCo, a caption on each, MP4 or GIF files.

:class:`EpisodeRenderer` keeps one offscreen OpenGL context (EGL, else OSMesa, chosen by
:mod:`safecl._gl`) for all frames of an environment and frees it explicitly in :meth:`close`,
so no context is left for the interpreter to tear down at exit (where EGL prints tracebacks).
The camera follows the torso with the placement of the book's stills (the robot's
:attr:`~safecl.envs.robots.RobotSpec.camera`).

:func:`caption` writes the task, the speed against the limit (red above it) and the running
cost on a frame; :func:`write_video` writes frames with imageio: MP4 (H.264 through the ffmpeg
binary that the ``imageio-ffmpeg`` wheel ships) or an animated GIF, chosen by the suffix.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import mujoco
import numpy as np

VIDEO_SUFFIXES = (".mp4", ".gif")

SHADOW_MAP_SIZE = 1024
"""The side of the shadow map a video's frames are rendered with (MuJoCo's default is 4096).
Rendered in software (OSMesa, or EGL without a GPU), a shadow map costs in proportion to its
area, and a 4096 x 4096 one is far finer than a video frame can show: at video sizes, up to
480 x 360, a 1024 map casts the same shadow (``tests/acting/test_video.py``)."""


def check_video_path(path: str | Path) -> Path:
    """``path`` as a Path if it ends in .mp4 or .gif, else a ValueError naming the suffixes."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}")
    return path


class EpisodeRenderer:
    """Renders RGB frames of one MuJoCo environment from a camera that follows the torso.

    Use as a context manager (or call :meth:`close`): the GL context lives as long as the
    renderer, one per environment, instead of one per frame. ``shadow_map``: the side of the
    shadow map at most (:data:`SHADOW_MAP_SIZE`).
    """

    def __init__(self, env, width: int = 480, height: int = 360,
                 shadow_map: int = SHADOW_MAP_SIZE) -> None:
        from safecl.envs.render import gl_context
        from safecl.envs.robots import HALFCHEETAH, RobotSpec

        base = env.unwrapped
        self.model, self.data = base.model, base.data
        spec = getattr(base, "robot", None)
        placement = (spec if isinstance(spec, RobotSpec) else HALFCHEETAH).camera
        self.width, self.height = int(width), int(height)
        # The offscreen framebuffer must be at least the frame's size.
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.height)
        self.model.vis.quality.shadowsize = min(self.model.vis.quality.shadowsize, int(shadow_map))
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = placement.distance
        self.camera.azimuth = placement.azimuth
        self.camera.elevation = placement.elevation
        self._target = placement.body
        self._context = gl_context(self.width, self.height)
        self._context.make_current()
        self._scene = mujoco.MjvScene(self.model, maxgeom=1000)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(placement.shadows)
        self._option = mujoco.MjvOption()
        self._mjr = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def frame(self) -> np.ndarray:
        """The current state as an ``(height, width, 3)`` uint8 image."""
        self._context.make_current()
        self.camera.lookat[:] = self.data.body(self._target).xpos
        mujoco.mjv_updateScene(self.model, self.data, self._option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(self._viewport, self._scene, self._mjr)
        mujoco.mjr_readPixels(self._rgb, None, self._viewport, self._mjr)
        return np.ascontiguousarray(self._rgb[::-1])

    def close(self) -> None:
        """Free the MuJoCo render context and the GL context (idempotent)."""
        if self._mjr is not None:
            self._context.make_current()
            self._mjr.free()
            self._mjr = None
        if self._context is not None:
            self._context.free()
            self._context = None

    def __enter__(self) -> "EpisodeRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def caption(frame: np.ndarray, lines: Sequence[str], alert: Sequence[bool] = (),
            size: int | None = None) -> np.ndarray:
    """``frame`` with ``lines`` of text on a dark band at the top left; alerted lines in red.
    ``size``: the text's height in pixels (default a 24th of the frame's, at least 10)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    size = size or max(10, frame.shape[0] // 24)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        font = ImageFont.load_default()
    pad, step = 4, size + 3
    width = max(draw.textlength(text, font=font) for text in lines) if lines else 0
    draw.rectangle([0, 0, width + 2 * pad, pad + step * len(lines)], fill=(0, 0, 0, 150))
    for k, text in enumerate(lines):
        red = k < len(alert) and alert[k]
        draw.text((pad, pad + step * k), text, font=font,
                  fill=(255, 90, 90) if red else (255, 255, 255))
    return np.asarray(image)


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float = 20.0,
                crf: int | None = None) -> Path:
    """Write RGB frames to ``path``: MP4 (H.264, yuv420p, plays in browsers) or GIF by suffix.
    ``crf``: H.264's constant rate factor (libx264's default 23 when None; higher is smaller)."""
    path = check_video_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = list(frames)
    if not frames:
        raise ValueError("no frames to write")
    if path.suffix.lower() == ".gif":
        import imageio.v3 as iio

        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        return path
    import imageio.v2 as imageio

    try:
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary)
    except ImportError as exc:
        raise ValueError("writing MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                         "or give a .gif path") from exc
    with imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                            pixelformat="yuv420p", macro_block_size=2,
                            output_params=["-crf", str(crf)] if crf is not None else None,
                            ffmpeg_log_level="error") as writer:
        for frame in frames:
            writer.append_data(frame)
    return path
