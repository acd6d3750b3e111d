"""Raw environment steps per second, one environment, random actions, one core.

Three levels for each robot (nominal task, paper fault model):

- ``make_env``: the full ``gymnasium.make`` stack (TimeLimit, OrderEnforcing, PassiveEnvChecker)
  with the safecl cost, resetting at episode ends;
- ``unwrapped``: the same environment's ``unwrapped.step`` (reward, observation, cost, no
  wrappers), resetting at episode ends;
- ``mj_step``: MuJoCo alone, ``frame_skip`` physics steps per control step plus
  ``mj_rnePostConstraint`` (what a Gymnasium MuJoCo step costs before any Python bookkeeping).

Actions are drawn beforehand, so the timings exclude the random number generator.
Usage: ``python benchmarks/raw_env_rate.py [--steps 20000] [--warmup 1000] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import mujoco
import numpy as np

from safecl.reporting.bench import step_through
from safecl.envs import ROBOT_SPECS, make_env


def _rate_wrapped(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    return len(actions) / step_through(env, actions)


def _rate_mujoco(model: mujoco.MjModel, data: mujoco.MjData, frame_skip: int, actions) -> float:
    mujoco.mj_resetData(model, data)
    start = time.perf_counter()
    for action in actions:
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=frame_skip)
        mujoco.mj_rnePostConstraint(model, data)
    return len(actions) / (time.perf_counter() - start)


def measure(robot: str, steps: int, warmup: int, seed: int = 0) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    spec = ROBOT_SPECS[robot]
    actions = rng.uniform(-1, 1, size=(warmup + steps, spec.act_size)).astype(np.float32)
    env = make_env(robot)
    base = env.unwrapped
    result = {}
    _rate_wrapped(env, actions[:warmup])
    result["make_env"] = _rate_wrapped(env, actions[warmup:])
    _rate_wrapped(base, actions[:warmup])
    result["unwrapped"] = _rate_wrapped(base, actions[warmup:])
    data = mujoco.MjData(base.model)
    _rate_mujoco(base.model, data, base.frame_skip, actions[:warmup])
    result["mj_step"] = _rate_mujoco(base.model, data, base.frame_skip, actions[warmup:])
    env.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--warmup", type=int, default=1_000)
    parser.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    rows = {robot: measure(robot, args.steps, args.warmup) for robot in ROBOT_SPECS}
    print(f"steps/s, {args.steps} steps after {args.warmup} warm-up, one core, "
          f"mujoco {mujoco.__version__}, {platform.processor() or platform.machine()}")
    print(f"{'robot':12s} {'make_env':>10s} {'unwrapped':>10s} {'mj_step':>10s}")
    for robot, r in rows.items():
        print(f"{robot:12s} {r['make_env']:10.0f} {r['unwrapped']:10.0f} {r['mj_step']:10.0f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"steps": args.steps, "warmup": args.warmup, "rates": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
