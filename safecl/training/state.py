"""The state a checkpoint carries: everything the next epoch of a run depends on.

Kept apart from the loop (:mod:`safecl.training.train`) because its dict is a file format:
every checkpoint already written holds these keys, so changing one is changing what old run
folders resume from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from safecl.envs import get_vec_env_state, set_vec_env_state, set_vec_task
from safecl.runfolder import arrays_to_tensors, tensors_to_arrays
from safecl.training.rollout import Collector


@dataclass
class TrainingState:
    """Everything the next epoch depends on, and its round trip through a checkpoint's dict.

    The collector holds the agent (networks, optimisers, EWC memory, Lagrange state), the
    observation normaliser, the episode tracker, the torch generator that samples actions, the
    vector env (simulator and RNG states) and the envs' current raw observations; ``epoch`` counts
    the epochs done and ``task`` is the task the envs are set to. The dict's keys and their
    meaning are those of every checkpoint already written, so that existing run folders keep
    resuming: ``epoch``, ``task``, ``agent``, ``normalizer``, ``tracker``, ``action_generator``,
    ``env_states``, ``obs``, ``config_hash`` and ``progress_csv`` (the log up to ``epoch``).
    numpy values travel as tensors (:func:`~safecl.runfolder.arrays_to_tensors`), so the dict
    loads with ``torch.load(weights_only=True)``.
    """

    collector: Collector
    epoch: int
    task: str

    def to_checkpoint(self, run_config_hash: str, progress_csv: str) -> dict[str, Any]:
        """The checkpoint's state dict (see :func:`safecl.runfolder.encode_checkpoint`)."""
        c = self.collector
        return {
            "epoch": self.epoch,
            "task": self.task,
            "agent": c.agent.state_dict(),
            "normalizer": arrays_to_tensors(c.normalizer.state_dict()),
            "tracker": c.tracker.state_dict(),
            "action_generator": c.generator.get_state(),
            "env_states": arrays_to_tensors(get_vec_env_state(c.envs)),
            "obs": arrays_to_tensors(c.obs),
            "config_hash": run_config_hash,
            "progress_csv": progress_csv,
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Put a checkpoint's state back; the envs take the task before their simulator states."""
        c = self.collector
        self.epoch = int(state["epoch"])
        self.task = state["task"]
        c.agent.load_state_dict(state["agent"])
        c.normalizer.load_state_dict(tensors_to_arrays(state["normalizer"]))
        c.tracker.load_state_dict(state["tracker"])
        c.generator.set_state(state["action_generator"])
        set_vec_task(c.envs, state["task"])
        set_vec_env_state(c.envs, tensors_to_arrays(state["env_states"]))
        c.obs = tensors_to_arrays(state["obs"])
