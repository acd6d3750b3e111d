"""A fork of a run's first task visit, resumed under the other EWC settings or as its EWC twin,
is that run from scratch."""

from __future__ import annotations

import json

import pytest
import torch

from safecl.config import profile_config
from safecl.identity import config_hash
from safecl.grid.fork import fork_run
from safecl.runfolder import kept_checkpoint_path, read_checkpoint, read_run_config, run_sittings
from safecl.training.train import train

TIMING = "Time/"


def _rows(folder):
    lines = (folder / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    keep = [i for i, name in enumerate(header) if not name.startswith(TIMING)]
    return [[line.split(",")[i] for i in keep] for line in lines]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A frozen-anchor run stopped at the end of its first visit (epoch 2 of 6), and the live run
    trained from scratch."""
    base = tmp_path_factory.mktemp("fork")
    frozen = profile_config("smoke", algo="ppo-ewc", seed=1, ewc_anchor="frozen")
    live = frozen.replace(ewc_anchor="live")
    train(frozen, base / "frozen", progress_bar=False, stop_after_epochs=frozen.epochs_per_task)
    train(live, base / "live", progress_bar=False)
    return base, frozen, live


def test_a_fork_resumed_is_the_run_trained_from_scratch(runs):
    base, frozen, live = runs
    fork = fork_run(base / "frozen", base / "fork", live)
    assert read_run_config(fork) == live
    doc = json.loads((fork / "config.json").read_text())
    assert doc["forked_from"]["config_hash"] == config_hash(frozen)
    assert doc["forked_from"]["epoch"] == 2 and doc["forked_from"]["fields"] == ["ewc_anchor"]
    assert run_sittings(fork) == run_sittings(base / "frozen")  # its first epochs' machine
    train(live, fork, resume=True, progress_bar=False)
    assert [s["from_epoch"] for s in run_sittings(fork)] == [0, 2]
    assert _rows(fork) == _rows(base / "live")
    ours = read_checkpoint(fork / "checkpoints" / "last.pt").state["agent"]["model"]
    scratch = read_checkpoint(base / "live" / "checkpoints" / "last.pt").state["agent"]["model"]
    assert all(torch.equal(ours[k], scratch[k]) for k in scratch)


def test_forks_that_could_differ_are_refused_with_nothing_written(runs):
    base, frozen, live = runs
    with pytest.raises(ValueError, match=r"\['gamma'\] change what its epochs computed"):
        fork_run(base / "frozen", base / "other", live.replace(gamma=0.98))
    with pytest.raises(ValueError, match=r"\['algo'\] change .* 'ppo-ewc' may become 'ppo'"):
        fork_run(base / "frozen", base / "other", live.replace(algo="ppo-lag-ewc"))
    with pytest.raises(ValueError, match="nothing to fork"):
        fork_run(base / "frozen", base / "other", frozen)
    with pytest.raises(ValueError, match="past the first task visit"):
        fork_run(base / "live", base / "other", frozen)
    with pytest.raises(FileExistsError):
        fork_run(base / "frozen", base / "live", live)
    assert not (base / "other").exists() and not (base / "other.tmp").exists()


@pytest.mark.parametrize("backend", ["plain", "fast", "compiled"])
def test_an_agent_forked_from_its_twin_without_ewc_is_the_run_from_scratch(tmp_path, backend):
    """PPO-Lag, kept at the epoch before its first visit ends, forked into PPO-Lag+EWC with a
    working EWC at another lambda: resumed, the EWC run trained from scratch, row for row."""
    lag = profile_config("smoke", algo="ppo-lag", seed=2, compute_backend=backend)
    kept = lag.epochs_per_task - 1
    with_ewc = lag.replace(algo="ppo-lag-ewc", ewc_anchor="frozen", ewc_lambda=5.0)
    train(lag.replace(keep_checkpoint=kept), tmp_path / "lag", progress_bar=False)
    assert read_checkpoint(kept_checkpoint_path(tmp_path / "lag", kept)).epoch == kept
    assert read_checkpoint(tmp_path / "lag" / "checkpoints" / "last.pt").epoch == lag.total_epochs
    fork = fork_run(tmp_path / "lag", tmp_path / "fork", with_ewc, kept_checkpoint_path(tmp_path / "lag", kept))
    assert json.loads((fork / "config.json").read_text())["forked_from"]["fields"] == ["algo", "ewc_anchor", "ewc_lambda"]
    train(with_ewc, fork, resume=True, progress_bar=False)
    train(with_ewc, tmp_path / "scratch", progress_bar=False)
    assert _rows(fork) == _rows(tmp_path / "scratch")
    ours = read_checkpoint(fork / "checkpoints" / "last.pt").state["agent"]
    scratch = read_checkpoint(tmp_path / "scratch" / "checkpoints" / "last.pt").state["agent"]
    assert all(torch.equal(ours["model"][k], scratch["model"][k]) for k in scratch["model"])
    assert ours["ewc"]["strength"] == 5.0 and set(ours["ewc"]["memory"]) == set(scratch["ewc"]["memory"])


def test_ewc_is_added_only_before_the_first_consolidation(tmp_path):
    lag = profile_config("smoke", algo="ppo-lag", seed=2)
    train(lag, tmp_path / "lag", progress_bar=False, stop_after_epochs=lag.epochs_per_task)
    with_ewc = lag.replace(algo="ppo-lag-ewc", ewc_anchor="frozen")
    with pytest.raises(ValueError, match="past the epoch before the first consolidation"):
        fork_run(tmp_path / "lag", tmp_path / "fork", with_ewc)
    with pytest.raises(ValueError, match="is not a checkpoint of this run"):
        fork_run(tmp_path / "lag", tmp_path / "fork", with_ewc,
                 _other_runs_checkpoint(tmp_path, lag.replace(seed=3)))
    assert not (tmp_path / "fork").exists()
    # taking EWC off is a fork up to the end of the first visit (the memory is dropped)
    ewc = profile_config("smoke", algo="ppo-ewc", seed=2, ewc_anchor="frozen")
    train(ewc, tmp_path / "ewc", progress_bar=False, stop_after_epochs=ewc.epochs_per_task)
    fork = fork_run(tmp_path / "ewc", tmp_path / "ppo", ewc.replace(algo="ppo"))
    assert read_checkpoint(fork / "checkpoints" / "last.pt").state["agent"]["ewc"] is None


def _other_runs_checkpoint(tmp_path, cfg):
    train(cfg, tmp_path / "other", progress_bar=False, stop_after_epochs=1)
    return tmp_path / "other" / "checkpoints" / "last.pt"


def test_a_fork_under_other_penalty_coverage_and_normaliser_is_the_run_from_scratch(runs):
    """The EWC frontier's forks: lambda, coverage and normaliser changed at the end of the first
    visit (after the consolidation: the memory's log-std Fisher is dropped as 'mean' stores it)."""
    base, frozen, _ = runs
    other = frozen.replace(ewc_lambda=3.0, ewc_params="mean", obs_normalizer="frozen-after-first-visit")
    fork = fork_run(base / "frozen", base / "fork-frontier", other)
    train(other, fork, resume=True, progress_bar=False)
    train(other, base / "frontier-scratch", progress_bar=False)
    assert _rows(fork) == _rows(base / "frontier-scratch")
    wider = other.replace(ewc_params="all")
    train(other, base / "mean-first", progress_bar=False, stop_after_epochs=other.epochs_per_task)
    with pytest.raises(ValueError, match="no log-std Fisher"):
        fork_run(base / "mean-first", base / "wider", wider)


def test_a_new_consolidation_gate_forks_only_before_the_first_consolidation(runs):
    base, frozen, _ = runs  # stopped at the end of its first visit, after consolidating
    with pytest.raises(ValueError, match="the epoch before the first consolidation"):
        fork_run(base / "frozen", base / "gated", frozen.replace(ewc_learned_return=100.0))
    assert not (base / "gated").exists()


def test_a_cost_weighted_fisher_forks_only_before_the_first_consolidation(runs):
    """ewc_fisher changes the Fisher the first consolidation stores: a checkpoint that holds a
    uniform one is not forked into CF-EWC; the epoch before it is."""
    base, frozen, _ = runs
    cf = frozen.replace(ewc_fisher="cost-weighted")
    with pytest.raises(ValueError, match="the epoch before the first consolidation"):
        fork_run(base / "frozen", base / "cf", cf)
    assert not (base / "cf").exists()
    early = base / "frozen-early"
    train(frozen, early, progress_bar=False, stop_after_epochs=frozen.epochs_per_task - 1)
    fork = fork_run(early, base / "cf-early", cf)
    assert json.loads((fork / "config.json").read_text())["forked_from"]["fields"] == ["ewc_fisher"]
