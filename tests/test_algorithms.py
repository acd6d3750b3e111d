"""The algorithm registry and the study's vocabulary: one definition, read everywhere."""

from __future__ import annotations

import subprocess
import sys

import pytest

from safecl import algorithms, config, metrics, study
from safecl.algorithms import ALGORITHMS, get_algorithm
from safecl.reporting import palette


def test_the_config_accepts_exactly_the_registrys_algorithms():
    assert algorithms.ALGORITHM_NAMES == tuple(ALGORITHMS)  # the registry's order is the study's
    for name in algorithms.ALGORITHM_NAMES:
        assert config.TrainConfig(algo=name).algo == name
    with pytest.raises(ValueError, match="unknown algorithm 'sac'; choose from"):
        config.TrainConfig(algo="sac")
    for a in ALGORITHMS.values():
        assert algorithms.uses_ewc(a.name) == a.name.endswith("-ewc") == a.uses_ewc
        assert algorithms.uses_trust_region(a.name) == a.trust_region
        assert metrics.AGENT_LABELS[a.name] == a.label and metrics.agent_label(a.name) == a.label
        assert palette.AGENT_COLORS[a.name] == palette.AGENT_COLORS[a.label] == a.colour
    with pytest.raises(ValueError, match="unknown algorithm 'sac'; choose from"):
        get_algorithm("sac")


def test_the_command_line_takes_every_registry_name_and_refuses_another(tmp_path, capsys):
    """``safecl train --algo NAME`` builds the config before anything else, so a name it accepts
    gets as far as the (missing) run folder to resume; one it refuses says so."""
    from safecl.cli import main

    def train_error(algo: str) -> str:
        with pytest.raises(SystemExit) as exc:
            main(["train", "--profile", "smoke", "--algo", algo, "--resume", "--out", str(tmp_path / "none")])
        assert exc.value.code == 2
        return capsys.readouterr().err

    for name in algorithms.ALGORITHM_NAMES:
        assert "nothing to resume" in train_error(name), name
    refused = train_error("sac")
    assert "unknown algorithm 'sac'" in refused and all(name in refused for name in algorithms.ALGORITHM_NAMES)


def test_the_entries_place_the_agents_in_the_paper_and_in_the_grids():
    from safecl import paper_numbers
    from safecl.grid import specs as grid

    for robot, table in paper_numbers.PAPER_TABLES.items():  # the paper's agents, in its tables' order
        for by_agent in table.values():
            assert tuple(by_agent) == algorithms.PAPER_AGENTS, robot
    assert not set(algorithms.EXTRA_AGENTS) & set(algorithms.PAPER_AGENTS)
    assert grid.DEFAULT_ALGOS["paper"] == algorithms.PAPER_AGENTS
    assert grid.DEFAULT_ALGOS["quick"] == algorithms.PAPER_AGENTS + algorithms.EXTRA_AGENTS


def _batch(agent, n: int = 128, obs_dim: int = 5) -> "RolloutBatch":
    """An epoch's worth of random data, acted by ``agent``'s own policy."""
    import torch

    from safecl.agents.buffer import RolloutBatch

    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(n, obs_dim, generator=gen)
    act, logp, _, _ = agent.model.step(obs, gen)
    adv_r, adv_c = torch.randn(n, generator=gen), torch.randn(n, generator=gen)
    return RolloutBatch(obs=obs, act=act, logp=logp, adv_r=(adv_r - adv_r.mean()) / adv_r.std(),
                        adv_c=adv_c - adv_c.mean(), ret_r=torch.randn(n, generator=gen),
                        ret_c=torch.randn(n, generator=gen), mean_episode_cost=30.0,
                        cost=torch.rand(n, generator=gen))


@pytest.mark.parametrize("name", algorithms.ALGORITHM_NAMES)
def test_every_entry_builds_an_agent_that_learns_from_one_batch_on_each_of_its_backends(name):
    """The class an entry names is an agent (its fast variant a subclass of it, and a fast
    agent), ``make_agent`` builds it on each backend the entry has, and one update moves its
    actor and both critics; an entry with EWC consolidates at a task's end."""
    import torch

    from safecl.agents import Agent, UpdateProgress, make_agent
    from safecl.fast.base import FastAgent

    a = get_algorithm(name)
    plain = a.agent_class()
    assert issubclass(plain, Agent) and not issubclass(plain, FastAgent)
    backends = {"plain": plain}
    if a.has_fast_variant:
        fast = a.agent_class(fast=True)
        assert issubclass(fast, plain) and issubclass(fast, FastAgent)
        backends["fast"] = fast
    for backend, cls in backends.items():
        cfg = config.profile_config("smoke", algo=name, compute_backend=backend, hidden_sizes=(8,))
        agent = make_agent(cfg, 5, 2)
        try:
            assert type(agent) is cls and (agent.ewc is not None) == a.uses_ewc
            batch = _batch(agent)
            before = {k: v.clone() for k, v in agent.model.state_dict().items()}
            logs = agent.update(batch, UpdateProgress(0, 10))
            assert logs and all(v == v for v in logs.values()), (backend, logs)
            moved = {k.split(".")[0] for k, v in agent.model.state_dict().items() if not torch.equal(v, before[k])}
            assert moved == {"actor", "reward_critic", "cost_critic"}, (backend, moved)
            if a.uses_ewc:
                agent.on_task_end("nominal", batch)
                assert list(agent.ewc.memory) == ["nominal"], backend
        finally:
            agent.close()
    without = algorithms.Algorithm("x", "X", "#000000", "safecl.agents.ppo:PPO")
    with pytest.raises(ValueError, match="'x' has no fast variant"):
        without.agent_class(fast=True)


def test_an_entry_without_a_fast_variant_runs_plain_and_refuses_the_fast_backends():
    """Its agent is built plain; a profile's faster backend gives way to plain for it (and only
    for it); an explicit fast backend is refused, at config time, naming the field."""
    from safecl.agents import Agent, make_agent
    from safecl.fast.base import FastAgent

    for a in (a for a in ALGORITHMS.values() if not a.has_fast_variant):
        assert not algorithms.has_fast_variant(a.name)
        with pytest.raises(ValueError, match=f"'{a.name}' has no fast variant"):
            a.agent_class(fast=True)
        for profile in config.PROFILES:
            cfg = config.profile_config(profile, algo=a.name)
            assert cfg.compute_backend == "plain", profile
            agent = make_agent(cfg.replace(hidden_sizes=(8,)), 17, 6)
            assert type(agent) is a.agent_class() and isinstance(agent, Agent)
            assert not isinstance(agent, FastAgent)
            for backend in ("fast", "compiled"):
                with pytest.raises(ValueError, match="'compute_backend'.*has no fast variant"):
                    config.profile_config(profile, algo=a.name, compute_backend=backend)
                with pytest.raises(ValueError, match="'compute_backend'"):
                    cfg.replace(compute_backend=backend)
    assert config.profile_config("quick", algo="ppo").compute_backend == "fast"
    assert config.profile_config("paper", algo="ppo").compute_backend == "compiled"


def test_vocabulary_and_registry_load_without_torch_or_mujoco():
    code = ("import sys; import safecl.study, safecl.algorithms, safecl.config; "
            "print(sorted({'torch', 'mujoco'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_robots_declare_the_studys_robots_tasks_and_fault_models():
    from safecl import envs
    from safecl.envs.schedule import TaskSchedule

    # every robot the study names has a spec, and every spec is a robot of the study
    assert tuple(envs.ROBOT_SPECS) == study.ROBOTS
    for spec in envs.ROBOT_SPECS.values():
        assert spec.fault_models == study.FAULT_MODELS
        for fault_model in study.FAULT_MODELS:
            assert spec.task_names(fault_model) == study.TASKS
    assert TaskSchedule.paper().sequence == study.PAPER_SEQUENCE == config.TrainConfig().tasks
    assert config.TrainConfig().epochs_per_task == study.PAPER_EPOCHS_PER_TASK


def test_an_ewc_twin_is_the_same_agent_with_the_penalty_attached_or_taken_off():
    from safecl.agents import make_agent
    from safecl.algorithms import ewc_twin

    twins = {a.name: ewc_twin(a.name) for a in ALGORITHMS.values()}
    assert any(twins.values())
    for name, twin in twins.items():
        a = get_algorithm(name)
        if twin is None:  # no other entry builds its agent with the other EWC setting
            assert not any(b.agent == a.agent and b.uses_ewc != a.uses_ewc for b in ALGORITHMS.values()
                           if b.trust_region == a.trust_region and b.constrained == a.constrained), name
            continue
        b = get_algorithm(twin)
        assert twins[twin] == name and b.uses_ewc != a.uses_ewc
        assert b.agent_class() is a.agent_class() and b.fast_agent == a.fast_agent
        assert (b.trust_region, b.constrained) == (a.trust_region, a.constrained)
        agents = [make_agent(config.profile_config("smoke", algo=n, hidden_sizes=(8,)), 5, 2) for n in (name, twin)]
        assert type(agents[0]) is type(agents[1])
        assert [x.ewc is not None for x in agents] == [a.uses_ewc, b.uses_ewc]
    with pytest.raises(ValueError, match="unknown algorithm"):
        ewc_twin("sac")


def test_greyed_mixes_a_colour_with_mid_grey():
    assert algorithms.greyed("#000000") == "#464646"
    assert algorithms.greyed("#ffffff", weight=1.0) == "#808080"
