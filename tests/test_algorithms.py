"""The algorithm registry and the study's vocabulary: one definition, read everywhere."""

from __future__ import annotations

import subprocess
import sys

import pytest

from safecl import algorithms, config, metrics, study
from safecl.algorithms import ALGORITHMS, get_algorithm
from safecl.reporting import plots


def test_the_config_accepts_exactly_the_registrys_algorithms_in_the_studys_order():
    # these first, in this order; an entry added to the registry follows them
    assert algorithms.ALGORITHM_NAMES[:10] == ("ppo", "ppo-ewc", "safe-ewc", "ppo-lag",
                                               "ppo-lag-ewc", "cpo", "cpo-ewc", "trpo", "cppo-pid",
                                               "replay-ppo")
    assert tuple(ALGORITHMS) == algorithms.ALGORITHM_NAMES  # none registered at run time
    for name in algorithms.ALGORITHM_NAMES:
        assert config.TrainConfig(algo=name).algo == name
    with pytest.raises(ValueError, match="unknown algorithm 'sac'; choose from"):
        config.TrainConfig(algo="sac")
    for a in ALGORITHMS.values():
        assert algorithms.uses_ewc(a.name) == a.name.endswith("-ewc") == a.uses_ewc
        assert a.trust_region == (a.name in ("cpo", "cpo-ewc", "trpo"))
        assert metrics.AGENT_LABELS[a.name] == a.label and metrics.agent_label(a.name) == a.label
        assert plots.AGENT_COLORS[a.name] == plots.AGENT_COLORS[a.label] == a.colour
    with pytest.raises(ValueError, match="unknown algorithm 'sac'; choose from"):
        get_algorithm("sac")


def test_the_entries_place_the_agents_in_the_paper_and_in_the_grids():
    assert algorithms.PAPER_AGENTS == ("cpo", "ppo-ewc", "safe-ewc")  # the paper's table order
    assert algorithms.EXTRA_AGENTS == ("ppo-lag", "ppo-lag-ewc", "cpo-ewc")
    from safecl.experiments import grid

    assert grid.DEFAULT_ALGOS["paper"] == algorithms.PAPER_AGENTS
    assert grid.DEFAULT_ALGOS["quick"] == algorithms.PAPER_AGENTS + algorithms.EXTRA_AGENTS
    from safecl import paper_numbers

    for robot, table in paper_numbers.PAPER_TABLES.items():  # the paper printed these three
        assert {agent for by_agent in table.values() for agent in by_agent} == set(algorithms.PAPER_AGENTS)


def test_every_entry_resolves_to_an_agent_and_its_fast_variant_where_it_has_one():
    from safecl.agents import Agent, make_agent
    from safecl.fast.base import FastAgent

    # the study's agents with a fast variant keep it; a new entry needs one only if it has one
    # (tests/agents/test_new_algorithm.py adds one without)
    with_fast = {"ppo", "ppo-ewc", "safe-ewc", "ppo-lag", "ppo-lag-ewc", "cpo", "cpo-ewc", "trpo",
                 "cppo-pid"}
    assert with_fast <= {a.name for a in ALGORITHMS.values() if a.has_fast_variant}
    assert not ALGORITHMS["replay-ppo"].has_fast_variant
    for a in ALGORITHMS.values():
        if not a.has_fast_variant:
            continue
        cls, fast = a.agent_class(), a.agent_class(fast=True)
        assert issubclass(cls, Agent) and issubclass(fast, cls) and issubclass(fast, FastAgent), a.name
        for backend, expected in (("plain", cls), ("fast", fast)):
            agent = make_agent(config.profile_config("smoke", algo=a.name, compute_backend=backend), 17, 6)
            assert type(agent) is expected and (agent.ewc is not None) == a.uses_ewc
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


def test_each_agent_with_ewc_has_its_twin_without_it_but_safe_ewc():
    from safecl.algorithms import ewc_twin

    pairs = {"ppo": "ppo-ewc", "ppo-lag": "ppo-lag-ewc", "cpo": "cpo-ewc"}
    for without, with_ewc in pairs.items():
        assert ewc_twin(without) == with_ewc and ewc_twin(with_ewc) == without
    assert ewc_twin("safe-ewc") is None and ewc_twin("trpo") is None and ewc_twin("cppo-pid") is None
    with pytest.raises(ValueError, match="unknown algorithm"):
        ewc_twin("sac")


def test_greyed_mixes_a_colour_with_mid_grey():
    assert algorithms.greyed("#000000") == "#464646"
    assert algorithms.greyed("#ffffff", weight=1.0) == "#808080"
