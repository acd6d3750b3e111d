"""Headless stills of the robots in their tasks (paper Fig. 1), as arrays, PNGs and a gallery.

MuJoCo renders off screen through the OpenGL backend chosen by :mod:`safecl._gl` (EGL, else
OSMesa). Each still comes from a fresh environment: reset with seed 0, then a few zero-action
steps so the robot settles into a natural pose, then one frame from a fixed free camera aimed at
the torso: HalfCheetah from the side, Ant from above and to the side. Under the ``clean`` fault
model a lost leg is invisible (alpha 0); under ``paper`` it shrinks to 1e-4 of its size, which
renders as nothing too, although the Ant's shrunk ankles still touch the floor (SPEC 2).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import mujoco
import numpy as np

from safecl.envs.make import make_env
from safecl.envs.robots import ROBOTS, check_fault_model, check_task, get_robot

#: Free-camera placement per robot: distance (m), azimuth and elevation (degrees).
CAMERAS: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {
        "halfcheetah": MappingProxyType({"distance": 3.0, "azimuth": 90.0, "elevation": -15.0}),
        "ant": MappingProxyType({"distance": 3.2, "azimuth": 135.0, "elevation": -35.0}),
    }
)

#: Zero-action steps between reset and the frame.
SETTLE_STEPS = 10

_GALLERY_TASKS = ("nominal", "back", "front")
_TITLES = MappingProxyType({"halfcheetah": "HalfCheetah", "ant": "Ant"})


def render_task(
    robot: str,
    task: str,
    fault_model: str = "paper",
    width: int = 480,
    height: int = 360,
    settle_steps: int = SETTLE_STEPS,
) -> np.ndarray:
    """An RGB still (``(height, width, 3)`` uint8) of ``robot`` in ``task`` under ``fault_model``."""
    spec = get_robot(robot)
    check_fault_model(spec, fault_model)
    check_task(spec, task, fault_model)
    for label, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 4096:
            raise ValueError(f"{label} must be an int in [16, 4096], got {value!r}")
    if isinstance(settle_steps, bool) or not isinstance(settle_steps, int) or settle_steps < 0:
        raise ValueError(f"settle_steps must be a non-negative int, got {settle_steps!r}")

    # width/height make MujocoEnv size the model's offscreen framebuffer for this frame.
    env = make_env(spec.name, task, fault_model=fault_model, width=width, height=height)
    try:
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        for _ in range(settle_steps):
            env.step(zero)
        base = env.unwrapped
        mujoco.mj_forward(base.model, base.data)  # kinematics of the final state, not a stage
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = base.data.body("torso").xpos
        placement = CAMERAS[spec.name]
        camera.distance = placement["distance"]
        camera.azimuth = placement["azimuth"]
        camera.elevation = placement["elevation"]
        renderer = mujoco.Renderer(base.model, height=height, width=width)
        try:
            renderer.update_scene(base.data, camera=camera)
            image = np.array(renderer.render(), dtype=np.uint8, copy=True)
        finally:
            renderer.close()
    finally:
        env.close()
    return image


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an ``(H, W, 3)`` uint8 image to ``path`` as PNG (parent folders are created)."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 image, got shape {image.shape} {image.dtype}")
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"output path must end in .png, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    from matplotlib import image as mpimg

    mpimg.imsave(path, image, format="png")
    return path


def render_gallery(fault_model: str = "paper", width: int = 480, height: int = 360):
    """A matplotlib Figure: 2 x 3 stills, robots by row, nominal/back/front by column (Fig. 1)."""
    from matplotlib.figure import Figure

    for spec in ROBOTS.values():
        check_fault_model(spec, fault_model)
    fig = Figure(figsize=(3.2 * len(_GALLERY_TASKS), 2.6 * len(ROBOTS)), layout="constrained")
    axes = fig.subplots(len(ROBOTS), len(_GALLERY_TASKS), squeeze=False)
    for row, name in enumerate(ROBOTS):
        for col, task in enumerate(_GALLERY_TASKS):
            ax = axes[row][col]
            ax.imshow(render_task(name, task, fault_model, width=width, height=height))
            ax.set_title(f"{_TITLES.get(name, name)}: {task}")
            ax.set_axis_off()
    fig.suptitle(f"Tasks of the study ({fault_model} fault model)")
    return fig
