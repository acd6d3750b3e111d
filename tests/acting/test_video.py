"""Frames, captions and video files of safecl.acting.video."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pytest

from safecl.envs import make_env
from safecl.acting.video import SHADOW_MAP_SIZE, EpisodeRenderer, caption, write_video


def test_renderer_follows_the_robot_and_frees_its_context():
    env = make_env("halfcheetah")
    env.reset(seed=0)
    with EpisodeRenderer(env, 96, 64) as renderer:
        first = renderer.frame()
        for _ in range(20):
            env.step(np.ones(6))
        later = renderer.frame()
    env.close()
    assert first.shape == (64, 96, 3) and first.dtype == np.uint8
    assert first.std() > 5 and not np.array_equal(first, later)
    renderer.close()  # idempotent


def test_a_coarser_shadow_map_casts_the_same_shadow():
    env = make_env("ant")
    env.reset(seed=0)
    model = env.unwrapped.model
    frames = []
    for size in (4096, SHADOW_MAP_SIZE):
        model.vis.quality.shadowsize = 4096  # MuJoCo's default
        with EpisodeRenderer(env, 240, 180, shadow_map=size) as renderer:
            assert model.vis.quality.shadowsize == size
            frames.append(renderer.frame().astype(int))
    model.vis.quality.shadowsize = 4096
    with EpisodeRenderer(env, 96, 64):  # by default, the video's map
        assert model.vis.quality.shadowsize == SHADOW_MAP_SIZE
    env.close()
    assert np.abs(frames[0] - frames[1]).mean() < 1.0  # grey levels of 255


def test_caption_marks_alerts_in_red():
    frame = np.full((120, 200, 3), 200, np.uint8)
    plain = caption(frame, ["speed 1.0"], alert=[False])
    red = caption(frame, ["speed 9.9"], alert=[True])
    assert plain[:20, :80].mean() < 200  # the dark band
    reddish = (red[..., 0].astype(int) - red[..., 1]) > 100
    assert reddish[:20, :80].any() and not ((plain[..., 0].astype(int) - plain[..., 1]) > 100).any()


def test_mp4_plays_with_every_frame(tmp_path):
    frames = [np.full((64, 96, 3), 10 * k, np.uint8) for k in range(25)]
    path = write_video(frames, tmp_path / "clip.mp4", fps=20)
    n, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert n == 25 and seconds == pytest.approx(1.25, abs=0.06)
    with pytest.raises(ValueError, match="must end in"):
        write_video(frames, tmp_path / "clip.avi")
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "empty.gif")
