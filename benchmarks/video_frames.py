"""What a video frame costs: MuJoCo's offscreen rendering at the shadow-map sizes a video can use.

The book's videos (the Watch chapter, ``safecl watch``) render every frame in software where there
is no GPU (OSMesa, or EGL without one). :class:`safecl.acting.video.EpisodeRenderer` renders with
a shadow map of :data:`~safecl.acting.video.SHADOW_MAP_SIZE` instead of MuJoCo's default 4096;
this times a frame of each robot at both sizes and two frame sizes, with the mean difference of
the two frames in grey levels, and writes ``<out-dir>/<date>-<cores>core-video-frames.json``
(an existing file of the same name is kept as ``*.json.old``).

Usage: ``python benchmarks/video_frames.py [--frames 40]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time
from pathlib import Path

import numpy as np

from safecl.acting.video import SHADOW_MAP_SIZE, EpisodeRenderer
from safecl.envs import make_env
from safecl.reporting.bench import machine_info
from safecl.study import ROBOTS

DEFAULT_SHADOW_MAP = 4096
"""MuJoCo's own shadow-map size (``model.vis.quality.shadowsize``)."""
FRAME_SIZES = ((240, 180), (480, 360))
"""The Watch chapter's panels, and ``safecl watch``'s default."""


def time_frames(robot: str, size: tuple[int, int], shadow_map: int, frames: int) -> tuple[float, np.ndarray]:
    """Milliseconds per frame (median of ``frames`` after one warm-up) and the last frame."""
    env = make_env(robot)
    env.reset(seed=0)  # the model's own map is MuJoCo's default, the renderer caps it at shadow_map
    try:
        with EpisodeRenderer(env, *size, shadow_map=shadow_map) as renderer:
            frame = renderer.frame()
            times = []
            for _ in range(frames):
                start = time.perf_counter()
                frame = renderer.frame()
                times.append(time.perf_counter() - start)
    finally:
        env.close()
    return float(np.median(times) * 1000), frame.astype(int)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40, help="frames timed per setting")
    parser.add_argument("--out-dir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args()
    info = machine_info()
    rows = []
    for robot in ROBOTS:
        for size in FRAME_SIZES:
            default_ms, default_frame = time_frames(robot, size, DEFAULT_SHADOW_MAP, args.frames)
            ours_ms, ours_frame = time_frames(robot, size, SHADOW_MAP_SIZE, args.frames)
            rows.append({"robot": robot, "width": size[0], "height": size[1],
                         "ms_default_map": default_ms, "ms_video_map": ours_ms,
                         "mean_grey_difference": float(np.abs(default_frame - ours_frame).mean())})
            print(f"video frames: {robot} {size[0]}x{size[1]}: {default_ms:.1f} ms with a "
                  f"{DEFAULT_SHADOW_MAP} map, {ours_ms:.1f} ms with {SHADOW_MAP_SIZE}", flush=True)
    doc = {"machine": info, "frames": args.frames, "default_map": DEFAULT_SHADOW_MAP,
           "video_map": SHADOW_MAP_SIZE, "made_at": datetime.datetime.now().isoformat(timespec="seconds"),
           "load": os.getloadavg(), "rows": rows}
    out = Path(args.out_dir)
    target = out / f"{datetime.date.today().isoformat()}-{info['cores']}core-video-frames.json"
    if target.exists():
        target.replace(target.with_name(f"{target.stem}.{datetime.datetime.now():%H%M%S}.json.old"))
    out.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"video frames: written {target}")


if __name__ == "__main__":
    main()
