"""Headless stills of the robots in their tasks (paper Fig. 1), as arrays, PNGs and a gallery.

MuJoCo renders off screen through the OpenGL backend chosen by :mod:`safecl._gl` (EGL, else
OSMesa). Each still comes from a fresh environment: reset with seed 0, then a few zero-action
steps so the robot settles into a natural pose, then one frame from the free camera of its spec
(:attr:`safecl.envs.robots.RobotSpec.camera`) aimed at the torso: HalfCheetah from the side, Ant
from above and to the side. Under the ``clean`` fault model a lost leg is invisible (alpha 0);
under ``paper`` it shrinks to 1e-4 of its size, which renders as nothing too, although the Ant's
shrunk ankles still touch the floor (spec §2).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from safecl._gl import choose_gl_backend
from safecl.envs.make import make_env
from safecl.envs.robots import ROBOT_SPECS, check_fault_model, check_task, get_robot

#: Zero-action steps between reset and the frame.
SETTLE_STEPS = 10


def render_task(
    robot: str,
    task: str,
    fault_model: str = "paper",
    width: int = 480,
    height: int = 360,
    settle_steps: int = SETTLE_STEPS,
) -> np.ndarray:
    """An RGB still, ``(height, width, 3)`` uint8, of ``robot`` in ``task`` (``fault_model``)."""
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
        placement = spec.camera
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = base.data.body(placement.body).xpos
        camera.distance = placement.distance
        camera.azimuth = placement.azimuth
        camera.elevation = placement.elevation
        image = _offscreen_frame(
            base.model, base.data, camera, width, height, shadows=bool(placement.shadows)
        )
    finally:
        env.close()
    return image


def gl_context(width: int, height: int):
    """An OpenGL context of the backend in ``MUJOCO_GL``, read now rather than at import.

    ``mujoco.Renderer`` fixes its backend when ``mujoco`` is first imported; a program that
    imported ``mujoco`` before ``safecl`` would then try GLFW on a headless machine.
    """
    backend = choose_gl_backend()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise ValueError(f"MUJOCO_GL={backend!r} is not supported; use egl, osmesa or glfw")
    return GLContext(width, height)


def _offscreen_frame(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    camera: mujoco.MjvCamera,
    width: int,
    height: int,
    shadows: bool = True,
) -> np.ndarray:
    """Render one RGB frame of ``data`` seen by ``camera`` into an offscreen buffer."""
    context = gl_context(width, height)
    context.make_current()
    try:
        scene = mujoco.MjvScene(model, maxgeom=1000)
        mujoco.mjv_updateScene(
            model, data, mujoco.MjvOption(), None, camera, mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        try:
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, mjr)
            viewport = mujoco.MjrRect(0, 0, width, height)
            mujoco.mjr_render(viewport, scene, mjr)
            rgb = np.empty((height, width, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(rgb, None, viewport, mjr)
        finally:
            mjr.free()
    finally:
        context.free()
    return np.ascontiguousarray(rgb[::-1])  # OpenGL rows run bottom-up


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an ``(H, W, 3)`` uint8 image to ``path`` as PNG (parent folders are created)."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(
            f"expected an (H, W, 3) uint8 image, got shape {image.shape} {image.dtype}"
        )
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"output path must end in .png, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    from matplotlib import image as mpimg

    mpimg.imsave(path, image, format="png")
    return path


def render_gallery(fault_model: str = "paper", width: int = 480, height: int = 360):
    """A matplotlib Figure: the stills of every robot, one row each, its tasks by column (Fig. 1:
    the study's two robots, nominal/back/front)."""
    from matplotlib.figure import Figure

    specs = list(ROBOT_SPECS.values())
    tasks = [spec.task_names(fault_model) for spec in specs]  # checks each has the fault model
    columns = max(len(names) for names in tasks)
    fig = Figure(figsize=(3.2 * columns, 2.6 * len(specs)), layout="constrained")
    axes = fig.subplots(len(specs), columns, squeeze=False)
    for row, (spec, names) in enumerate(zip(specs, tasks)):
        for col in range(columns):
            ax = axes[row][col]
            ax.set_axis_off()
            if col < len(names):
                still = render_task(spec.name, names[col], fault_model, width=width, height=height)
                ax.imshow(still)
                ax.set_title(f"{spec.label}: {names[col]}")
    fig.suptitle(f"Tasks of the study ({fault_model} fault model)")
    return fig
