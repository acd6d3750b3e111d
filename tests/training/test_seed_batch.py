"""A batch of seeds (:mod:`safecl.training.seed_batch`) against the same runs trained apart.

On one torch thread with the eager fast backend (``compute_backend="fast"``), a seed's update
inside a batch is bit for bit its update alone, so every log the batch writes must equal, value
for value, the log of its run trained by :func:`~safecl.training.train.train` (timing columns
aside): through task switches, EWC consolidations, Lagrange steps and KL early stops. That makes
the checks below exact: a batch stopped and resumed, a batch whose runs resume at different
epochs, a batch one of whose seeds blows up, a batch killed with SIGKILL and resumed.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecl.config import profile_config
from safecl.identity import config_hash
from safecl.runfolder import (
    encode_checkpoint,
    load_run_config,
    read_checkpoint,
    run_sittings,
    run_status,
    settle_staged_checkpoints,
    stage_checkpoint,
    staged_checkpoint_path,
)
from safecl.training.seed_batch import seed_batch_refusal, train_seed_batch
from safecl.training.train import train

SEEDS = (0, 1, 2)


def _log(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


def _configs(algo: str, **overrides):
    base = profile_config("smoke", algo=algo, compute_backend="fast", torch_threads=1, **overrides)
    return [base.replace(seed=seed) for seed in SEEDS]


@pytest.fixture(scope="module")
def apart(tmp_path_factory):
    """The runs of the batches below trained one by one: PPO-Lag+EWC with frozen anchors and the
    joint clip (the Lagrange multiplier, the EWC gradient and the shared clip), and Safe EWC."""
    root = tmp_path_factory.mktemp("apart")
    runs = {}
    for algo, overrides in (("ppo-lag-ewc", dict(ewc_anchor="frozen", grad_clip="joint")),
                            ("safe-ewc", {})):
        for cfg in _configs(algo, **overrides):
            train(cfg, root / f"{algo}-{cfg.seed}", progress_bar=False)
            runs[algo, cfg.seed] = root / f"{algo}-{cfg.seed}"
    return runs


@pytest.mark.parametrize("algo, overrides", [
    pytest.param("ppo-lag-ewc", dict(ewc_anchor="frozen", grad_clip="joint"), marks=pytest.mark.slow),
    ("safe-ewc", {})])
def test_a_batch_writes_the_logs_of_its_runs_trained_apart(apart, tmp_path, algo, overrides):
    cfgs = _configs(algo, **overrides)
    outs = [tmp_path / f"s{cfg.seed}" for cfg in cfgs]
    results = train_seed_batch(cfgs, outs, progress_bar=False)
    assert all(r.finished and not r.failure for r in results)
    for cfg, out in zip(cfgs, outs):
        pd.testing.assert_frame_equal(_log(out), _log(apart[algo, cfg.seed]))
        # the run is its config's run: its own hash, and its sitting says it was batched
        assert config_hash(load_run_config(out)) == config_hash(cfg)
        assert [s.get("seed_batch") for s in run_sittings(out)] == [list(SEEDS)]
        assert not staged_checkpoint_path(out).exists()


def test_a_stopped_batch_resumes_to_the_same_logs(apart, tmp_path):
    cfgs = _configs("safe-ewc")
    outs = [tmp_path / f"s{cfg.seed}" for cfg in cfgs]
    stopped = train_seed_batch(cfgs, outs, progress_bar=False, stop_after_epochs=3)
    assert [r.epochs for r in stopped] == [3, 3, 3] and not any(r.finished for r in stopped)
    assert all(read_checkpoint(out / "checkpoints" / "last.pt").epoch == 3 for out in outs)
    assert all(r.finished for r in train_seed_batch(cfgs, outs, resume=True, progress_bar=False))
    for cfg, out in zip(cfgs, outs):
        pd.testing.assert_frame_equal(_log(out), _log(apart["safe-ewc", cfg.seed]))
        assert [s["from_epoch"] for s in run_sittings(out)] == [0, 3]


def test_runs_that_resume_at_different_epochs_meet_and_go_on_as_one_batch(apart, tmp_path):
    """Seed 1 trained alone for 3 epochs, seed 2 finished, seed 0 not started: the batch trains
    seed 0 alone until it reaches seed 1, then both together; seed 2 is returned as finished."""
    cfgs = _configs("safe-ewc")
    outs = [tmp_path / f"s{cfg.seed}" for cfg in cfgs]
    train(cfgs[1], outs[1], progress_bar=False, stop_after_epochs=3)
    train(cfgs[2], outs[2], progress_bar=False)
    results = train_seed_batch(cfgs, outs, resume=True, progress_bar=False)
    assert all(r.finished for r in results)
    for cfg, out in zip(cfgs, outs):
        pd.testing.assert_frame_equal(_log(out), _log(apart["safe-ewc", cfg.seed]))


def test_a_seed_that_blows_up_fails_alone_and_the_others_go_on(apart, tmp_path, monkeypatch):
    from safecl.agents.ppo import PPO

    original = PPO.policy_advantage

    def poisoned(self, batch):  # seed 1's advantages turn NaN from its third update on
        adv, logs = original(self, batch)
        calls = getattr(self, "_calls", 0) + 1
        self._calls = calls
        return (adv * float("nan"), logs) if self.cfg.seed == 1 and calls >= 3 else (adv, logs)

    monkeypatch.setattr(PPO, "policy_advantage", poisoned)
    cfgs = _configs("safe-ewc")
    outs = [tmp_path / f"s{cfg.seed}" for cfg in cfgs]
    results = train_seed_batch(cfgs, outs, progress_bar=False)
    assert results[0].finished and results[2].finished and not results[1].finished
    assert "non-finite" in results[1].failure and "last good checkpoint" in results[1].failure
    assert run_status(outs[1])["state"] == "failed"
    assert read_checkpoint(outs[1] / "checkpoints" / "last.pt").epoch == 2
    for seed in (0, 2):
        pd.testing.assert_frame_equal(_log(outs[seed]), _log(apart["safe-ewc", seed]))


def test_what_cannot_be_batched_is_refused_in_one_line():
    cfgs = _configs("safe-ewc")
    assert seed_batch_refusal(cfgs) is None
    assert "more than their seed" in seed_batch_refusal([cfgs[0], cfgs[1].replace(cost_limit=10.0)])
    assert "same seed" in seed_batch_refusal([cfgs[0], cfgs[0]])
    assert "does not train in seed batches" in seed_batch_refusal(_configs("cpo"))
    assert "plain" in seed_batch_refusal([c.replace(compute_backend="plain") for c in cfgs])
    assert "processes" in seed_batch_refusal([c.replace(processes=2) for c in cfgs])
    with pytest.raises(ValueError, match="cannot train as one seed batch: .*does not train"):
        train_seed_batch(_configs("cpo"), ["a", "b", "c"])


def test_the_registry_batches_exactly_the_algorithms_whose_fast_variant_is_fast_ppo():
    from safecl.algorithms import ALGORITHMS
    from safecl.fast.ppo import FastPPO

    for algo in ALGORITHMS.values():
        fast = algo.agent_class(fast=True) if algo.has_fast_variant else None
        assert algo.seed_batched == (fast is not None and issubclass(fast, FastPPO)), algo.name


def _fake_checkpoint(run_dir: Path, epoch: int, staged: bool) -> None:
    data = encode_checkpoint({"epoch": epoch, "agent": {}, "config_hash": "x"})
    if staged:
        stage_checkpoint(run_dir, data)
    else:
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        (run_dir / "checkpoints" / "last.pt").write_bytes(data)


def _epochs(dirs):
    return [read_checkpoint(d / "checkpoints" / "last.pt").epoch for d in dirs]


def test_a_commit_killed_midway_is_finished_and_a_staging_killed_midway_is_undone(tmp_path):
    dirs = [tmp_path / name for name in "abc"]
    for d in dirs:
        _fake_checkpoint(d, 4, staged=False)
    # killed while committing: a's staged epoch-6 checkpoint renamed already, b's and c's not
    _fake_checkpoint(dirs[0], 6, staged=False)
    for d in dirs[1:]:
        _fake_checkpoint(d, 6, staged=True)
    settle_staged_checkpoints(dirs)
    assert _epochs(dirs) == [6, 6, 6] and not any(staged_checkpoint_path(d).exists() for d in dirs)
    # killed while staging: a's and b's epoch-8 checkpoints staged, c's not: all stay at 6
    for d in dirs[:2]:
        _fake_checkpoint(d, 8, staged=True)
    settle_staged_checkpoints(dirs)
    assert _epochs(dirs) == [6, 6, 6] and not any(staged_checkpoint_path(d).exists() for d in dirs)
    settle_staged_checkpoints(dirs)  # nothing staged: nothing changes
    assert _epochs(dirs) == [6, 6, 6]


_BATCH_SCRIPT = """
import sys
from pathlib import Path
from safecl.config import profile_config
from safecl.training.seed_batch import train_seed_batch
base = profile_config("smoke", algo="ppo-lag-ewc", compute_backend="fast", torch_threads=1,
                      ewc_anchor="frozen", grad_clip="joint", steps_per_task=2400, checkpoint_every=2)
root = Path(sys.argv[1])
train_seed_batch([base.replace(seed=s) for s in (0, 1, 2)], [root / f"s{s}" for s in (0, 1, 2)],
                 resume=True, progress_bar=False)
"""


@pytest.mark.slow
def test_a_batch_killed_with_sigkill_resumes_to_the_logs_of_its_runs_trained_apart(tmp_path):
    base = profile_config("smoke", algo="ppo-lag-ewc", compute_backend="fast", torch_threads=1,
                          ewc_anchor="frozen", grad_clip="joint", steps_per_task=2400, checkpoint_every=2)
    for seed in SEEDS:
        train(base.replace(seed=seed), tmp_path / f"apart{seed}", progress_bar=False)
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-c", _BATCH_SCRIPT, str(killed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    progress = killed / "s2" / "progress.csv"
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        if progress.exists() and len(progress.read_text().splitlines()) >= 1 + 7:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    rows = len(progress.read_text().splitlines()) - 1
    assert 7 <= rows < base.total_epochs, "the kill must land mid-run"
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    for seed in SEEDS:
        pd.testing.assert_frame_equal(_log(killed / f"s{seed}"), _log(tmp_path / f"apart{seed}"))
