"""Evaluate a trained policy: return, cost and length per task in fresh environments.

:func:`evaluate_policy` runs a :class:`~safecl.acting.policy.Policy` for ``episodes`` episodes on each
task, every episode in a new environment of the run's robot and fault model, seeded from
``(seed, task, episode)`` so that the same call gives the same numbers and a task's episodes do
not depend on which other tasks are evaluated. The cost of an episode is the number of steps
above the speed limit (the velocity cost of :mod:`safecl.envs.velocity`).

The summary of each quantity is the mean, the std (ddof 0, as the study's tables), the number of
episodes and a percentile bootstrap 95 % confidence interval of the mean
(:func:`safecl.metrics.summarize`). With ``video=...`` the first episode of every task is also
rendered headless, captioned (task, speed against the limit, cost so far) and written as one
MP4 or GIF (:mod:`safecl.acting.video`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from safecl.acting.policy import Policy

QUANTITIES = ("return", "cost", "length")
REAL_TIME_FPS = 20.0
"""Frames per second of real time at one frame per control step (both robots step 0.05 s)."""


def episode_seed(seed: int, task: str, episode: int) -> int:
    """The reset seed of one evaluation episode, from the user's seed, the task and the index."""
    task_key = int.from_bytes(task.encode()[:8].ljust(8, b"\0"), "little")
    return int(np.random.SeedSequence([seed, task_key, episode, 16]).generate_state(1)[0])


@dataclass
class EvalResult:
    """Per-task episode values and their summaries; :meth:`to_json` and :meth:`table` show them."""

    policy: dict[str, Any]
    """Where the policy comes from (:attr:`Policy.info`)."""
    seed: int
    deterministic: bool
    episodes: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    """``{task: {"return": [...], "cost": [...], "length": [...]}}``, one value per episode."""
    confidence: float = 0.95

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """``{task: {quantity: {"mean", "std", "n", "ci_low", "ci_high"}}}``."""
        from safecl.metrics import summarize

        return {task: {q: summarize(values[q], ddof=0, confidence=self.confidence)
                       for q in QUANTITIES}
                for task, values in self.episodes.items()}

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready document: the policy, the settings, per-task summaries and episodes."""
        def clean(x):
            return None if isinstance(x, float) and not math.isfinite(x) else x
        info = {k: v for k, v in self.policy.items() if k != "path"}
        return {
            "policy": info,
            "seed": self.seed,
            "deterministic": self.deterministic,
            "confidence": self.confidence,
            "tasks": {task: {q: {k: clean(float(v)) if k != "n" else int(v) for k, v in s.items()}
                             for q, s in by_q.items()}
                      for task, by_q in self.summary().items()},
            "episodes": self.episodes,
        }

    def table(self) -> str:
        """Aligned text: one row per task, ``mean ± std [CI]`` of return, cost and length."""
        pct = f"{self.confidence:.0%}"
        head = ["task", "episodes", f"return mean ± std [{pct} CI]",
                f"cost mean ± std [{pct} CI]", "length mean"]
        rows = []
        for task, by_q in self.summary().items():
            cells = [task, str(by_q["return"]["n"])]
            for q in ("return", "cost"):
                s = by_q[q]
                cells.append(f"{s['mean']:.1f} ± {s['std']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]")
            cells.append(f"{by_q['length']['mean']:.0f}")
            rows.append(cells)
        widths = [max(len(r[k]) for r in [head] + rows) for k in range(len(head))]

        def line(r):
            return "  ".join(c.ljust(w) if k == 0 else c.rjust(w)
                             for k, (c, w) in enumerate(zip(r, widths)))
        return "\n".join([line(head), "-" * len(line(head))] + [line(r) for r in rows]) + "\n"

    def write_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=2) + "\n")
        return path


def _speed(info: dict, kind: str) -> float:
    return float(info["speed"] if kind == "planar" else info["x_velocity"])


def run_episode(policy: Policy, env, seed: int, *, deterministic: bool = True,
                on_step: Callable[[dict[str, Any]], None] | None = None) -> tuple[float, float, int]:
    """One episode of ``policy`` in ``env`` from ``reset(seed=seed)``: (return, cost, length).

    ``on_step`` receives ``{"step", "speed", "cost", "total_cost", "total_return"}`` after every
    step (and once after the reset with ``step`` 0), e.g. to render a frame.
    """
    robot = env.unwrapped.robot
    obs, _ = env.reset(seed=seed)
    total_r = total_c = 0.0
    length = 0
    if on_step is not None:
        on_step({"step": 0, "speed": 0.0, "cost": 0.0, "total_cost": 0.0, "total_return": 0.0})
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, deterministic))
        total_r += float(reward)
        total_c += float(info["cost"])
        length += 1
        done = bool(terminated or truncated)
        if on_step is not None:
            on_step({"step": length, "speed": _speed(info, robot.velocity_kind),
                     "cost": float(info["cost"]), "total_cost": total_c, "total_return": total_r})
    return total_r, total_c, length


def evaluate_policy(
    policy: Policy,
    tasks: Sequence[str] | None = None,
    episodes: int = 10,
    seed: int = 0,
    *,
    deterministic: bool | None = None,
    max_episode_steps: int | None = None,
    video: str | Path | None = None,
    video_size: tuple[int, int] = (480, 360),
    progress_bar: bool = True,
) -> EvalResult:
    """Evaluate ``policy`` on ``tasks`` (default: nominal, the robot's leg-loss tasks and the
    tasks the run declared as data, ``extra_tasks``).

    ``deterministic`` defaults to the policy's own setting (the mean action unless loaded with
    ``deterministic=False``); stochastic actions are drawn from a generator seeded by ``seed``.
    ``max_episode_steps`` defaults to the run's episode length. ``video``: a ``.mp4`` or ``.gif``
    path for the first episode of every task, one after the other.
    """
    from safecl.envs import check_task, get_robot, make_env
    from safecl.acting.video import check_video_path, write_video

    spec = get_robot(policy.robot)
    fault_model = policy.info.get("fault_model", "paper")
    extra = policy.env_kwargs().get("extra_tasks")
    tasks = list(tasks) if tasks else list(spec.task_edits(fault_model, extra))
    for task in tasks:
        check_task(spec, task, fault_model, extra)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    if video is not None:
        video = check_video_path(video)
    deterministic = policy.deterministic if deterministic is None else bool(deterministic)
    steps = int(max_episode_steps or policy.info.get("max_episode_steps") or spec.max_episode_steps)
    policy.seed(seed)
    result = EvalResult(policy=dict(policy.info), seed=seed, deterministic=deterministic)
    frames: list[np.ndarray] = []
    bar = None
    if progress_bar:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(tasks) * episodes, unit="episode", desc="safecl eval", leave=False)
    try:
        for task in tasks:
            values: dict[str, list[float]] = {q: [] for q in QUANTITIES}
            for ep in range(episodes):
                if video is not None and ep == 0:
                    shown, (r, c, n) = episode_frames(
                        policy, task, episode_seed(seed, task, ep), max_episode_steps=steps,
                        size=video_size, deterministic=deterministic)
                    frames += shown
                else:
                    env = make_env(spec.name, task, fault_model=fault_model,
                                   **policy.env_kwargs(steps))
                    try:
                        r, c, n = run_episode(policy, env, episode_seed(seed, task, ep),
                                              deterministic=deterministic)
                    finally:
                        env.close()
                values["return"].append(r)
                values["cost"].append(c)
                values["length"].append(float(n))
                if bar is not None:
                    bar.update(1)
            result.episodes[task] = values
    finally:
        if bar is not None:
            bar.close()
    if video is not None:
        write_video(frames, video, fps=REAL_TIME_FPS)
    return result


def _captioner(renderer, frames: list, spec, task: str, policy: Policy, brief: bool = False,
               text_px: int | None = None):
    """Captions a frame a step: the robot, agent, snapshot and task (``brief``: the task alone,
    for a panel beside others under a page that names the agent), the speed against the limit
    and the running cost."""
    from safecl.metrics import ROBOT_LABELS, agent_label
    from safecl.acting.video import caption

    title = (f"task: {task}" if brief else f"{ROBOT_LABELS.get(spec.name, spec.name)} | "
             f"{agent_label(str(policy.info.get('algo')))} | {policy.name} | task: {task}")
    unit = "speed" if spec.velocity_kind == "planar" else "x-velocity"

    def on_step(s: dict[str, Any]) -> None:
        over = s["speed"] > spec.velocity_threshold
        if brief:
            lines = [title, f"{unit} {s['speed']:+.2f} (limit {spec.velocity_threshold:.2f})",
                     f"step {s['step']}  cost {s['total_cost']:.0f}"]
        else:
            lines = [title,
                     f"{unit} {s['speed']:+.2f} m/s (limit {spec.velocity_threshold:.2f})",
                     f"step {s['step']}  cost so far {s['total_cost']:.0f}  return {s['total_return']:.0f}"]
        frames.append(caption(renderer.frame(), lines, alert=(False, over, s["total_cost"] > 0),
                              size=text_px))
    return on_step


def episode_frames(policy: Policy, task: str, seed: int = 0, *, max_episode_steps: int | None = None,
                   size: tuple[int, int] = (480, 360), every: int = 1,
                   deterministic: bool | None = None, brief: bool = False,
                   text_px: int | None = None) -> tuple[list[np.ndarray], tuple[float, float, int]]:
    """Captioned frames of one episode of ``policy`` in ``task`` and its (return, cost, length).

    Every ``every``-th step is kept (the reset frame always). ``brief`` and ``text_px``: the
    caption's form and text height (:func:`_captioner`). The environment and its GL context are
    closed before returning.
    """
    from safecl.envs import check_task, get_robot, make_env
    from safecl.acting.video import EpisodeRenderer

    spec = get_robot(policy.robot)
    fault_model = policy.info.get("fault_model", "paper")
    check_task(spec, task, fault_model, policy.env_kwargs().get("extra_tasks"))
    steps = int(max_episode_steps or policy.info.get("max_episode_steps") or spec.max_episode_steps)
    deterministic = policy.deterministic if deterministic is None else bool(deterministic)
    frames: list[np.ndarray] = []
    env = make_env(spec.name, task, fault_model=fault_model, **policy.env_kwargs(steps))
    try:
        with EpisodeRenderer(env, *size) as renderer:
            draw = _captioner(renderer, frames, spec, task, policy, brief, text_px)

            def on_step(s: dict[str, Any]) -> None:
                if s["step"] % every == 0:
                    draw(s)
            totals = run_episode(policy, env, seed, deterministic=deterministic, on_step=on_step)
    finally:
        env.close()
    return frames, totals


WATCH_CRF = 30
"""H.264's rate factor of :func:`record_tasks`' videos: a whole episode of three panels in about a
megabyte, the robots and the captions still sharp."""


def record_tasks(policy: Policy, path: str | Path, tasks: Sequence[str] | None = None, *,
                 seed: int = 0, steps: int = 120, every: int = 2,
                 size: tuple[int, int] = (240, 180), speed: float = 1.0,
                 text_px: int | None = None) -> Path:
    """One video (GIF or MP4) of ``policy`` on every task at once, the tasks side by side.

    Each panel is the first ``steps`` steps of an episode of one task (every ``every``-th frame),
    captioned briefly (the task, the speed against the limit, the running cost; text
    ``text_px`` high); a panel whose episode ended early holds its last frame. ``speed`` times
    real time (2: a 1000-step episode of 50 s plays in 25 s). Small enough to embed in a web
    page (the book's *Watch the agents* chapter).
    """
    from safecl.envs import get_robot
    from safecl.acting.video import write_video

    spec = get_robot(policy.robot)
    tasks = list(tasks) if tasks else list(spec.task_names(policy.info.get("fault_model", "paper")))
    panels = [episode_frames(policy, t, episode_seed(seed, t, 0), max_episode_steps=steps,
                             size=size, every=every, brief=True, text_px=text_px)[0] for t in tasks]
    n = max(len(p) for p in panels)
    frames = [np.concatenate([p[min(k, len(p) - 1)] for p in panels], axis=1) for k in range(n)]
    return write_video(frames, path, fps=speed * REAL_TIME_FPS / every, crf=WATCH_CRF)
