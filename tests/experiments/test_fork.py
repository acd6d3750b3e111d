"""A fork of a run's first task visit, resumed under the other EWC anchor, is that run from scratch."""

from __future__ import annotations

import json

import pytest
import torch

from safecl.config import profile_config
from safecl.identity import config_hash
from safecl.experiments.fork import fork_run
from safecl.runfolder import read_checkpoint, read_run_config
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
    train(live, fork, resume=True, progress_bar=False)
    assert _rows(fork) == _rows(base / "live")
    ours = read_checkpoint(fork / "checkpoints" / "last.pt").state["agent"]["model"]
    scratch = read_checkpoint(base / "live" / "checkpoints" / "last.pt").state["agent"]["model"]
    assert all(torch.equal(ours[k], scratch[k]) for k in scratch)


def test_forks_that_could_differ_are_refused_with_nothing_written(runs):
    base, frozen, live = runs
    with pytest.raises(ValueError, match=r"\['ewc_lambda'\] change what its epochs computed"):
        fork_run(base / "frozen", base / "other", live.replace(ewc_lambda=5.0))
    with pytest.raises(ValueError, match="nothing to fork"):
        fork_run(base / "frozen", base / "other", frozen)
    with pytest.raises(ValueError, match="past the first task visit"):
        fork_run(base / "live", base / "other", frozen)
    with pytest.raises(FileExistsError):
        fork_run(base / "frozen", base / "live", live)
    assert not (base / "other").exists() and not (base / "other.tmp").exists()
