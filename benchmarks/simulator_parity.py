"""Is the simulator why our HalfCheetah learns differently? Step both from the same state.

The authors ran ``HalfCheetah-v4`` on MuJoCo 2.3.3 with Gymnasium 0.28.1 (the pins of their
``safety-gymnasium``); this project runs ``HalfCheetah-v5`` on the MuJoCo and Gymnasium of
``requirements-lock.txt``. From one start state and one sequence of random actions, this script
steps:

- ours: ``HalfCheetah-v5`` and ``HalfCheetah-v4`` in this environment;
- theirs: ``HalfCheetah-v4`` in a side environment with the authors' pins, made on first use in
  ``--side-env`` (a virtual environment outside the project; nothing of it enters the project's);

and prints the largest difference of the physics state (qpos and qvel) after chosen steps. Equal
to rounding for the first steps and parting later means the same physics under chaotic dynamics,
not a different simulator. The result goes to ``benchmarks/results/<date>-simulator-parity.json``,
which the Method chapter reads.

    python benchmarks/simulator_parity.py                 # makes the side environment once
    python benchmarks/simulator_parity.py --steps 100 --seed 3
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
AUTHORS_PINS = ("mujoco==2.3.3", "gymnasium[mujoco]==0.28.1", "numpy<2")
CHECK_STEPS = (1, 5, 20, 50, 100, 200)

# Run by the side environment's Python: the authors' HalfCheetah-v4 from the given state.
REPLAY = """
import json, sys
import numpy as np
import gymnasium, mujoco
data = np.load(sys.argv[1])
env = gymnasium.make("HalfCheetah-v4").unwrapped
env.reset(seed=0)
env.set_state(data["qpos0"], data["qvel0"])
states = []
for action in data["actions"]:
    env.step(action)
    states.append(np.concatenate([env.data.qpos, env.data.qvel]))
np.save(sys.argv[2], np.array(states))
print(json.dumps({"mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__}))
"""


def rollout(env_id: str, qpos0: np.ndarray, qvel0: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The physics state after each action, in this environment."""
    import gymnasium

    env = gymnasium.make(env_id).unwrapped
    env.reset(seed=0)
    env.set_state(qpos0, qvel0)
    states = []
    for action in actions:
        env.step(action)
        states.append(np.concatenate([env.data.qpos, env.data.qvel]))
    env.close()
    return np.array(states)


def side_python(folder: Path) -> Path:
    """The side environment's interpreter, made (with the authors' pins) when it is missing."""
    python = folder / "bin" / "python"
    if not python.exists():
        print(f"making the side environment {folder} ({', '.join(AUTHORS_PINS)})", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(folder)], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check", *AUTHORS_PINS],
                   check=True, stdin=subprocess.DEVNULL)  # a no-op once they are there
    return python


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200, help="actions stepped (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start state and the actions")
    parser.add_argument("--side-env", default=str(Path.home() / ".cache" / "safecl" / "side-envs" / "authors-mujoco"),
                        help="where the side environment with the authors' pins lives")
    parser.add_argument("--out", default=None, help="result JSON (default benchmarks/results/<date>-simulator-parity.json)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be at least 1")

    import gymnasium
    import mujoco

    env = gymnasium.make("HalfCheetah-v5").unwrapped
    env.reset(seed=args.seed)
    qpos0, qvel0 = env.data.qpos.copy(), env.data.qvel.copy()
    rng = np.random.default_rng(args.seed)
    actions = rng.uniform(env.action_space.low, env.action_space.high,
                          size=(args.steps, env.action_space.shape[0]))
    env.close()

    ours_v5 = rollout("HalfCheetah-v5", qpos0, qvel0, actions)
    ours_v4 = rollout("HalfCheetah-v4", qpos0, qvel0, actions)
    with tempfile.TemporaryDirectory() as tmp:
        inputs, outputs = Path(tmp) / "start.npz", Path(tmp) / "theirs.npy"
        np.savez(inputs, qpos0=qpos0, qvel0=qvel0, actions=actions)
        done = subprocess.run([str(side_python(Path(args.side_env))), "-c", REPLAY, str(inputs), str(outputs)],
                              check=True, capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
        theirs_versions = json.loads(done.stdout.strip().splitlines()[-1])
        theirs = np.load(outputs)

    def gaps(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
        return {str(k): float(np.abs(a[k - 1] - b[k - 1]).max()) for k in CHECK_STEPS if k <= len(a)}

    result = {
        "made_at": dt.datetime.now().isoformat(timespec="seconds"),
        "seed": args.seed, "steps": args.steps,
        "ours": {"env": "HalfCheetah-v5", "mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__},
        "theirs": {"env": "HalfCheetah-v4", **theirs_versions},
        "max_state_difference": {
            "ours v5 vs theirs v4": gaps(ours_v5, theirs),
            "ours v5 vs ours v4": gaps(ours_v5, ours_v4),
        },
    }
    out = Path(args.out) if args.out else ROOT / "benchmarks" / "results" / f"{dt.date.today()}-simulator-parity.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    for name, by_step in result["max_state_difference"].items():
        print(f"{name}: " + ", ".join(f"step {k}: {v:.1e}" for k, v in by_step.items()))
    print(f"written {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
