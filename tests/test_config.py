"""Config validation names the bad field; profiles and overrides (the hash: test_identity.py)."""

import pytest

from safecl.config import TrainConfig, parse_override, profile_config
from safecl.study import PAPER_SEQUENCE


def test_defaults_are_the_paper_hyperparameters():
    cfg = TrainConfig()
    assert cfg.tasks == PAPER_SEQUENCE and cfg.total_steps == 8_000_000
    assert (cfg.num_envs, cfg.steps_per_epoch, cfg.epochs_per_task, cfg.total_epochs) == (10, 20_000, 50, 400)
    assert (cfg.gamma, cfg.gae_lambda, cfg.clip_ratio, cfg.target_kl) == (0.99, 0.95, 0.2, 0.02)
    assert (cfg.minibatch_size, cfg.update_iters, cfg.actor_lr, cfg.max_grad_norm) == (64, 40, 3e-4, 40.0)
    assert (cfg.ewc_lambda, cfg.cost_beta, cfg.cost_limit) == (10.0, 5.0, 25.0)
    assert (cfg.lagrange_init, cfg.lagrange_lr) == (0.001, 0.035)
    assert (cfg.trust_region_kl, cfg.cg_iters, cfg.cg_damping) == (0.01, 15, 0.1)
    paper = profile_config("paper")
    assert paper.compute_backend == "compiled" and paper.replace(compute_backend="plain") == cfg


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"algo": "sac"}, "algo"),
        ({"ewc_lambda": -1.0}, "ewc_lambda"),
        ({"cost_beta": -5.0}, "cost_beta"),
        ({"steps_per_epoch": 20_001}, "steps_per_epoch"),
        ({"tasks": ("nominal", "middle")}, "tasks"),
        ({"tasks": ()}, "tasks"),
        ({"robot": "hopper"}, "robot"),
        ({"num_envs": 0}, "num_envs"),
        ({"steps_per_task": 30_000}, "steps_per_task"),
        ({"ewc_anchor": "detached"}, "ewc_anchor"),
        ({"keep_checkpoint": 0}, "keep_checkpoint"),
        ({"keep_checkpoint": 401}, "keep_checkpoint"),
        ({"keep_checkpoint": True}, "keep_checkpoint"),
    ],
)
def test_bad_values_fail_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=f"'{field}'"):
        TrainConfig(**changes)


def test_overrides_parse_types():
    assert parse_override("ewc_lambda=25") == ("ewc_lambda", 25.0)
    assert parse_override("tasks=nominal,back") == ("tasks", ("nominal", "back"))
    assert parse_override("anneal_actor_lr=false") == ("anneal_actor_lr", False)
    with pytest.raises(ValueError, match="unknown config field"):
        parse_override("lr=1")
    with pytest.raises(ValueError, match="expected int"):
        parse_override("num_envs=four")
    with pytest.raises(ValueError, match="unknown profile"):
        profile_config("huge")


@pytest.mark.parametrize("changes, message", [
    ({"actor_lr": float("inf")}, "'actor_lr': must be a finite number"),
    ({"gamma": float("nan")}, "'gamma': must be a finite number"),
    ({"num_envs": 512, "steps_per_epoch": 1024, "steps_per_task": 2048}, "'num_envs': must be at most 256"),
    ({"hidden_sizes": (64,) * 9}, "'hidden_sizes': at most 8"),
    ({"hidden_sizes": (10_000,)}, "'hidden_sizes': at most 8 integer layer widths of at most 4096"),
])
def test_non_finite_and_oversized_values_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        profile_config("smoke", **changes)
