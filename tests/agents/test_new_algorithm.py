"""The README's recipe for a new algorithm, followed: an agent class overriding one hook of PPO,
one Algorithm entry registered without a fast variant, a setting as a config field whose default
leaves every run's name alone; then built, labelled and trained at the smoke scale."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest
import torch

from safecl import columns as C
from safecl import metrics as M
from safecl.agents import make_agent
from safecl.agents.buffer import RolloutBatch
from safecl.agents.ppo import PPO
from safecl.algorithms import (
    ALGORITHM_NAMES,
    ALGORITHMS,
    Algorithm,
    get_algorithm,
    register_algorithm,
    unregister_algorithm,
)
from safecl.config import TrainConfig, profile_config
from safecl.identity import config_hash
from safecl.reporting import palette, plots


# Step 1: the agent class, PPO with one hook overridden: every advantage shifted by a constant
# (which the clipped surrogate does not ignore: it moves the ratios that clipping stops).
class OffsetPPO(PPO):
    def policy_advantage(self, batch: RolloutBatch) -> tuple[torch.Tensor, dict[str, float]]:
        offset = getattr(self.cfg, "advantage_offset", 0.0)
        return batch.adv_r + offset, {"Misc/AdvantageOffset": offset}


# Step 2: its entry, with no fast variant (fast_agent=None): plain only.
OFFSET_PPO = Algorithm("ppo-offset", "PPO+offset", "#123456", f"{__name__}:{OffsetPPO.__qualname__}")


# Step 3: its setting, a config field whose default (0: PPO's advantage) behaves as before. Here
# a subclass stands in for the field added to TrainConfig in safecl/config.py.
@dataclasses.dataclass(frozen=True)
class ConfigWithOffset(TrainConfig):
    advantage_offset: float = 0.0


@pytest.fixture
def offset_ppo():
    """Registered as the module holding the agent would, at its end (and taken out afterwards,
    so that the other tests see the study's algorithms only)."""
    register_algorithm(OFFSET_PPO)
    try:
        yield OFFSET_PPO
    finally:
        unregister_algorithm(OFFSET_PPO.name)
    assert tuple(ALGORITHMS) == ALGORITHM_NAMES


def test_a_registered_algorithm_is_built_plain_labelled_and_coloured(offset_ppo):
    assert "ppo-offset" in ALGORITHMS and "ppo-offset" not in ALGORITHM_NAMES  # not the study's
    cfg = profile_config("quick", algo="ppo-offset")
    assert cfg.compute_backend == "plain"  # the profile's fast backend gives way: it has none
    agent = make_agent(cfg.replace(hidden_sizes=(8,)), 17, 6)
    assert type(agent) is OffsetPPO and agent.ewc is None
    with pytest.raises(ValueError, match="'compute_backend'.*has no fast variant"):
        cfg.replace(compute_backend="fast")
    assert M.agent_label("ppo-offset") == M.AGENT_LABELS["ppo-offset"] == "PPO+offset"
    assert palette.AGENT_COLORS["ppo-offset"] == palette.AGENT_COLORS["PPO+offset"] == "#123456"
    assert plots.agent_color("PPO+offset") == "#123456"


def test_registering_refuses_a_clash_and_keeps_the_study_algorithms(offset_ppo):
    assert register_algorithm(OFFSET_PPO) is OFFSET_PPO  # again: nothing changes
    with pytest.raises(ValueError, match="registered already"):
        register_algorithm(dataclasses.replace(OFFSET_PPO, colour="#000000"))
    with pytest.raises(ValueError, match="study's algorithms"):
        unregister_algorithm("ppo")
    with pytest.raises(ValueError, match=r"\[a-z\]"):
        register_algorithm(dataclasses.replace(OFFSET_PPO, name="PPO offset"))
    unregister_algorithm("ppo-offset")
    with pytest.raises(ValueError, match="unknown algorithm 'ppo-offset'"):
        get_algorithm("ppo-offset")
    with pytest.raises(ValueError, match="unknown algorithm 'ppo-offset'"):
        TrainConfig(algo="ppo-offset")
    register_algorithm(OFFSET_PPO)


def test_a_new_field_at_its_default_leaves_every_runs_name_alone_by_rule():
    """safecl/identity.py hashes a field outside KEYED_ALWAYS only away from its default: no list
    names the new field."""
    for algo in ALGORITHM_NAMES:
        cfg = profile_config("paper", algo=algo)
        with_field = ConfigWithOffset.from_dict(cfg.to_dict())
        assert config_hash(with_field) == config_hash(cfg), algo
        assert config_hash(with_field.replace(advantage_offset=0.5)) != config_hash(cfg), algo


def test_a_registered_algorithm_trains_at_the_smoke_scale(offset_ppo, tmp_path):
    """One epoch per task, beside PPO on the same seed: the same first rollout (the update comes
    after it), another actor loss (the hook)."""
    from safecl.training.train import train

    base = profile_config("smoke", algo="ppo", tasks=("nominal", "back"), steps_per_task=400)
    toy = ConfigWithOffset.from_dict({**base.to_dict(), "algo": "ppo-offset",
                                      "advantage_offset": 0.5})
    logs = {}
    for name, cfg in (("ppo", base), ("toy", toy)):
        assert train(cfg, tmp_path / name, progress_bar=False).finished
        logs[name] = pd.read_csv(tmp_path / name / "progress.csv")
    ppo, offset = logs["ppo"], logs["toy"]
    assert offset[C.TASK_NAME].tolist() == ["nominal", "back"]
    assert offset["Misc/AdvantageOffset"].eq(0.5).all()
    assert offset[C.RETURN].iloc[0] == ppo[C.RETURN].iloc[0]
    assert offset[C.LOSS_ACTOR].iloc[0] != ppo[C.LOSS_ACTOR].iloc[0]
