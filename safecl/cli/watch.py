"""``safecl render`` and ``safecl eval``: a still of a robot in a task, and a trained policy
evaluated (and filmed) in the tasks."""

from __future__ import annotations

import argparse

from safecl.cli.common import UsageError, comma_list


def add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render a still image of a robot in a task (headless)",
        description="Render a still of ROBOT in TASK to a PNG file, headless (EGL or OSMesa).",
    )
    p.add_argument("--robot", required=True, help="halfcheetah or ant")
    p.add_argument("--task", default="nominal", help="nominal, back or front (default nominal)")
    p.add_argument(
        "--fault-model",
        default="paper",
        help="paper (the authors' edits, default) or clean (the leg is really gone)",
    )
    p.add_argument("--out", required=True, help="output PNG path")
    p.add_argument("--width", type=int, default=480, help="image width in pixels (default 480)")
    p.add_argument("--height", type=int, default=360, help="image height in pixels (default 360)")
    p.set_defaults(func=_run_render)


def _run_render(args: argparse.Namespace) -> None:
    from safecl.envs import check_fault_model, check_task, get_robot, render_task, save_png

    spec = get_robot(args.robot)  # ValueError naming the valid robots, tasks, fault models
    check_fault_model(spec, args.fault_model)
    check_task(spec, args.task, args.fault_model)
    if not str(args.out).lower().endswith(".png"):
        raise UsageError(f"--out must be a .png path, got {args.out!r}")
    image = render_task(
        spec.name, args.task, args.fault_model, width=args.width, height=args.height
    )
    path = save_png(image, args.out)
    print(f"wrote {path} ({image.shape[1]}x{image.shape[0]}, {spec.name} {args.task}, "
          f"{args.fault_model} fault model)")


def add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="evaluate a trained run's policy per task (return, cost, length; optional video)",
        description=(
            "Load a policy snapshot of RUN (a run folder) and run it for N episodes on each task "
            "in fresh environments; print return, cost (steps above the speed limit) and episode "
            "length per task: mean, std and a bootstrap 95% confidence interval of the mean. "
            "Snapshots: 'last' and one per task visit, e.g. visit3-front (see safecl.acting.policy)."
        ),
        epilog="Example: safecl eval runs/x --checkpoint visit1-back --tasks nominal,back "
        "--episodes 10 --json eval.json --video x.mp4",
    )
    p.add_argument("run", metavar="RUN", help="run folder (with policies/)")
    p.add_argument("--checkpoint", default="last", metavar="NAME",
                   help="policy snapshot: last (default), visit<k>-<task> or a .pt path; "
                   "--list-checkpoints shows them")
    p.add_argument("--list-checkpoints", action="store_true", help="list the run's snapshots and exit")
    p.add_argument("--tasks", default=None, metavar="T1,T2",
                   help="comma list of tasks (default: nominal and the robot's leg-loss tasks)")
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes per task (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the episodes (default 0)")
    p.add_argument("--stochastic", action="store_true",
                   help="sample actions from the Gaussian policy (default: its mean)")
    p.add_argument("--max-episode-steps", type=int, default=None, metavar="T",
                   help="episode time limit (default: the run's)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    p.add_argument("--video", default=None, metavar="FILE",
                   help="write one episode per task as a captioned video: .mp4 or .gif")
    p.add_argument("--size", default="480x360", metavar="WxH", help="video frame size (default 480x360)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_eval)


def _run_eval(args: argparse.Namespace) -> None:
    from safecl.acting.evaluate import evaluate_policy
    from safecl.acting.policy import list_policies, load_policy
    from safecl.acting.video import check_video_path

    if args.list_checkpoints:
        names = list_policies(args.run)
        print("\n".join(names) if names else f"{args.run}: no policy snapshots")
        return
    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        raise UsageError(f"--max-episode-steps must be at least 1, got {args.max_episode_steps}")
    if args.video:
        check_video_path(args.video)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must be WIDTHxHEIGHT, e.g. 480x360, got {args.size!r}") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096) or width % 2 or height % 2:
        raise UsageError(f"--size needs even sides between 16 and 4096, got {args.size!r}")
    tasks = comma_list(args.tasks) if args.tasks else None
    policy = load_policy(args.run, args.checkpoint)
    result = evaluate_policy(policy, tasks, args.episodes, args.seed,
                             deterministic=not args.stochastic,
                             max_episode_steps=args.max_episode_steps, video=args.video,
                             video_size=(width, height), progress_bar=not args.no_progress)
    info = policy.info
    print(f"{info['robot']} / {info['algo']} / seed {info['seed']}: policy {policy.name!r} "
          f"(epoch {info['epoch']}, {info['total_steps']} steps, trained last on "
          f"{info['task']!r}); {'stochastic' if args.stochastic else 'deterministic'} actions, "
          f"{args.episodes} episode(s) per task, seed {args.seed}")
    print(result.table(), end="")
    if args.json:
        print(f"wrote {result.write_json(args.json)}")
    if args.video:
        print(f"wrote {args.video}")
