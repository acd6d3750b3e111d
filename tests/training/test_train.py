"""End-to-end behaviour of the training loop: logs, determinism, SIGKILL-and-resume, refusals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from safecl import columns as C
from safecl.config import profile_config
from safecl.runfolder import RunFolderError, read_checkpoint, run_sittings, run_status
from safecl.training.train import NonFiniteLossError, train

# The authors' SafePO log format, spelled out: a rename in safecl.columns must fail this test.
SAFEPO_COLUMNS = ["Metrics/EpRet", "Metrics/EpCost", "Metrics/EpLen", "Train/Epoch",
                  "Train/TotalSteps", "Train/KL", "Train/StopIter", "Loss/Loss_actor",
                  "Loss/Loss_reward_critic", "Loss/Loss_cost_critic", "Time/Rollout",
                  "Time/Update", "Time/Total"]


def deterministic_part(path: Path) -> pd.DataFrame:
    df = pd.read_csv(path / "progress.csv")
    return df[[c for c in df.columns if not c.startswith("Time/")]]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    cfg = profile_config("smoke", algo="safe-ewc")
    out = tmp_path_factory.mktemp("runs") / "a"
    train(cfg, out, progress_bar=False)
    return cfg, out


def test_run_folder_and_progress_log(smoke_run):
    cfg, out = smoke_run
    assert (out / "config.json").exists() and (out / "checkpoints" / "last.pt").exists()
    df = pd.read_csv(out / "progress.csv")
    assert len(df) == cfg.total_epochs == 6
    for column in SAFEPO_COLUMNS + [C.TASK_NAME, C.TASK_VISIT, C.RETURN_SHAPED,
                                    C.LOSS_EWC, "Eval/nominal/EpRet", "Eval/back/EpRet",
                                    C.TIME_STEPS_PER_SECOND, C.WINDOW_PURE]:
        assert column in df.columns, column
    assert df[C.TASK_NAME].tolist() == ["nominal"] * 2 + ["back"] * 2 + ["nominal"] * 2
    assert df[C.TASK_VISIT].tolist() == [0, 0, 0, 0, 1, 1]
    assert df[C.TOTAL_STEPS].tolist() == [400 * (i + 1) for i in range(6)]
    # evaluation at the last epoch of each visit, on every task of the sequence
    evaluated = df["Eval/back/EpRet"].notna().tolist()
    assert evaluated == [False, True, False, True, False, True]
    assert df.loc[evaluated, "Eval/nominal/EpLen"].eq(100).all()
    # the EWC penalty is zero until the first task visit has been consolidated
    assert df[C.LOSS_EWC].iloc[:2].eq(0).all() and df[C.LOSS_EWC].iloc[2:].gt(0).all()
    # the shaped return is r - 5 c: below the task return whenever any cost was paid
    both = df[[C.RETURN, C.RETURN_SHAPED, C.COST]].dropna()
    np.testing.assert_allclose(both[C.RETURN_SHAPED],
                               both[C.RETURN] - 5 * both[C.COST], atol=1e-3)


def test_checkpoint_loads_with_weights_only(smoke_run):
    _, out = smoke_run
    outer = torch.load(out / "checkpoints" / "last.pt", weights_only=True)  # no code runs
    assert outer["format"] == 2 and outer["epoch"] == 6
    state = read_checkpoint(out / "checkpoints" / "last.pt").state  # checksum verified
    assert state["epoch"] == 6 and set(state["agent"]["ewc"]["memory"]) == {"nominal", "back"}
    assert state["progress_csv"] == (out / "progress.csv").read_bytes().decode()
    # The keys every checkpoint of the study has: changing them would stop committed runs resuming.
    assert list(state) == ["epoch", "task", "agent", "normalizer", "tracker", "action_generator",
                           "env_states", "obs", "config_hash", "progress_csv"]


def test_same_seed_twice_is_identical_and_another_seed_differs(smoke_run, tmp_path):
    cfg, out = smoke_run
    train(cfg, tmp_path / "b", progress_bar=False)
    pd.testing.assert_frame_equal(deterministic_part(out), deterministic_part(tmp_path / "b"))
    train(cfg.replace(seed=1), tmp_path / "c", progress_bar=False)
    assert not deterministic_part(out).equals(deterministic_part(tmp_path / "c"))


def test_refuses_finished_or_different_runs_and_overwrites_on_request(smoke_run, tmp_path):
    cfg, out = smoke_run
    with pytest.raises(RunFolderError, match="finished run"):
        train(cfg, out, progress_bar=False)
    with pytest.raises(RunFolderError, match="different run.*seed"):
        train(cfg.replace(seed=5), out, progress_bar=False)
    assert train(cfg, out, resume=True, progress_bar=False).finished  # a finished run is kept
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    with pytest.raises(RunFolderError, match="holds no run"):
        train(cfg, tmp_path / "junk", progress_bar=False)
    with pytest.raises(RunFolderError, match="not a run folder"):
        train(cfg, tmp_path / "junk", overwrite=True, progress_bar=False)
    assert (tmp_path / "junk" / "notes.txt").read_text() == "mine"


def test_interrupted_run_resumes_to_the_same_log(smoke_run, tmp_path):
    cfg, out = smoke_run
    partial = tmp_path / "p"
    result = train(cfg, partial, progress_bar=False, stop_after_epochs=3)
    assert not result.finished and len(pd.read_csv(partial / "progress.csv")) == 3
    with pytest.raises(RunFolderError, match="--resume"):
        train(cfg, partial, progress_bar=False)
    assert train(cfg, partial, resume=True, progress_bar=False).finished
    pd.testing.assert_frame_equal(deterministic_part(out), deterministic_part(partial))
    # each sitting is recorded with the machine it ran on, from the epoch it started at
    sittings = run_sittings(partial)
    assert [s["from_epoch"] for s in sittings] == [0, 3]
    assert all(s["machine"]["cpu"] and s["machine"]["torch_threads"] == cfg.torch_threads for s in sittings)
    assert [s["from_epoch"] for s in run_sittings(out)] == [0]


@pytest.mark.slow
def test_sigkill_at_any_moment_then_resume_matches_uninterrupted(tmp_path):
    """A real process killed with SIGKILL mid-epoch, resumed with --resume (ppo-lag-ewc: EWC
    memory and Lagrange state must both survive)."""
    args = ["--robot", "halfcheetah", "--algo", "ppo-lag-ewc", "--seed", "2", "--profile", "smoke",
            "--set", "steps_per_task=2400", "--set", "checkpoint_every=2", "--no-progress"]
    cfg = profile_config("smoke", algo="ppo-lag-ewc", seed=2, steps_per_task=2400, checkpoint_every=2)
    train(cfg, tmp_path / "full", progress_bar=False)

    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "safecl.cli", "train", *args, "--out", str(killed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 600  # a loaded machine takes minutes to reach epoch 7
    progress = killed / "progress.csv"
    while time.time() < deadline:
        if progress.exists() and len(progress.read_text().splitlines()) >= 1 + 7:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    rows = len(progress.read_text().splitlines()) - 1
    assert 7 <= rows < cfg.total_epochs, "the kill must land mid-run"
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    pd.testing.assert_frame_equal(deterministic_part(tmp_path / "full"), deterministic_part(killed))


@pytest.mark.slow
def test_non_finite_loss_stops_with_a_clear_error_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    from safecl.agents.ppo import PPO

    original = PPO.policy_advantage
    calls = {"n": 0}

    def poisoned(self, batch):
        calls["n"] += 1
        adv, logs = original(self, batch)
        return (adv * float("nan"), logs) if calls["n"] > 2 else (adv, logs)

    monkeypatch.setattr(PPO, "policy_advantage", poisoned)
    cfg = profile_config("smoke", algo="ppo")
    with pytest.raises(NonFiniteLossError, match="non-finite.*last good checkpoint"):
        train(cfg, tmp_path / "nan", progress_bar=False)
    state = read_checkpoint(tmp_path / "nan" / "checkpoints" / "last.pt").state
    assert state["epoch"] == 2
    assert all(torch.isfinite(p).all() for p in state["agent"]["model"].values())


@pytest.mark.slow
def test_nan_observations_stop_the_run_as_non_finite_though_the_networks_are_finite(tmp_path, monkeypatch):
    """The actor refuses a NaN mean (NonFiniteActorError) before torch.distributions would: the
    run stops with its one-line error, is marked failed and keeps its last good checkpoint."""
    from safecl.agents.networks import ActorCritic

    original, poisoned = ActorCritic.step, {"on": False}

    def step(self, obs, generator, deterministic=False):
        return original(self, obs * float("nan") if poisoned["on"] else obs, generator, deterministic)

    monkeypatch.setattr(ActorCritic, "step", step)
    cfg = profile_config("smoke", algo="ppo", compute_backend="plain")
    with pytest.raises(NonFiniteLossError, match="non-finite values in epoch 3 .*mean is not finite.*last good"):
        train(cfg, tmp_path / "nan", progress_bar=False,
              on_epoch=lambda row: poisoned.update(on=row[C.EPOCH] >= 2))
    assert run_status(tmp_path / "nan")["state"] == "failed"
    assert read_checkpoint(tmp_path / "nan" / "checkpoints" / "last.pt").epoch == 2


@pytest.mark.slow
def test_a_value_error_is_not_taken_for_a_blow_up_while_the_networks_are_finite(tmp_path, monkeypatch):
    """Only a FloatingPointError, or an error met once the parameters are no longer finite, stops
    a run as non-finite: a ValueError that merely says "invalid values" stays what it is."""
    from safecl.agents.ppo import PPO

    original, calls = PPO.update, {"n": 0}

    def update(self, batch, progress):
        calls["n"] += 1
        if calls["n"] == 3:
            raise ValueError("the batch holds invalid values")
        return original(self, batch, progress)

    monkeypatch.setattr(PPO, "update", update)
    cfg = profile_config("smoke", algo="ppo", compute_backend="plain")
    with pytest.raises(ValueError, match="^the batch holds invalid values$") as caught:
        train(cfg, tmp_path / "run", progress_bar=False)
    assert not isinstance(caught.value, NonFiniteLossError)
    assert run_status(tmp_path / "run")["state"] == "running"  # resumable, not failed


@pytest.mark.slow
def test_cli_train_and_bad_config_exit_2(tmp_path, capsys):
    from safecl.cli import main

    assert main(["train", "--profile", "smoke", "--algo", "ppo-ewc", "--out", str(tmp_path / "r"),
                 "--no-progress", "--set", "tasks=nominal,back"]) == 0
    assert "finished after 4/4 epochs" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["train", "--profile", "smoke", "--algo", "sac", "--out", str(tmp_path / "s")])
    assert exc.value.code == 2
    assert "'algo'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["train", "--profile", "smoke", "--set", "ewc_lambda=-1", "--out", str(tmp_path / "s")])
    assert exc.value.code == 2 and not (tmp_path / "s").exists()


def test_actions_are_mapped_onto_the_bounds_without_clipping():
    from safecl.training.rollout import scale_action

    low, high = np.array([-1.0, 0.0]), np.array([1.0, 4.0])
    out = scale_action(np.array([[0.5, 0.5], [-3.0, 2.0]], dtype=np.float32), low, high)
    np.testing.assert_allclose(out, [[0.5, 3.0], [-3.0, 6.0]])  # affine, out-of-range kept


# --- collection: the two paths, the bootstrap observation, SafePO's EpRet ---------------------


def _collector(cfg):
    from safecl.agents import make_agent
    from safecl.agents.normalization import RunningMeanStd
    from safecl.envs import make_vec_env
    from safecl.training.rollout import Collector, EpisodeTracker

    envs = make_vec_env(cfg.robot, cfg.num_envs, cfg.seed, task=cfg.tasks[0],
                        fault_model=cfg.fault_model, **cfg.env_kwargs())
    obs_dim = envs.single_observation_space.shape[0]
    agent = make_agent(cfg, obs_dim, envs.single_action_space.shape[0])
    obs, _ = envs.reset(seed=cfg.seed)
    return Collector(cfg, envs, agent, RunningMeanStd((obs_dim,)),
                     EpisodeTracker(cfg.num_envs, cfg.episode_window),
                     torch.Generator().manual_seed(cfg.seed), obs)


@pytest.mark.parametrize("robot", ["halfcheetah", "ant"])
@pytest.mark.parametrize("bootstrap_obs", ["raw", "normalized"])
def test_fast_collection_gives_the_plain_collections_batch(robot, bootstrap_obs):
    """The two paths round differently, and MuJoCo amplifies a 1e-7 difference in an action to
    O(1) within tens of steps; with the actor's mean held at 0 both draw bit-identical actions,
    so the trajectories are the same and the batches may differ only by the critics' rounding.
    200 steps per env and a 100-step time limit: two time-limit cuts per env in the epoch."""
    from safecl.agents.networks import linear_layers

    cfg = profile_config("smoke", robot=robot, bootstrap_obs=bootstrap_obs)
    batches, logs = [], []
    for backend in (None, "fast"):
        collector = _collector(cfg.replace(compute_backend=backend))
        with torch.no_grad():
            for p in linear_layers(collector.agent.model.actor.mean)[-1].parameters():
                p.zero_()
        batch, log = collector.collect(visit_id=0)
        batches.append(batch)
        logs.append(log)
    plain, fast = batches
    for name in ("obs", "act", "logp", "adv_r", "adv_c", "ret_r", "ret_c"):
        torch.testing.assert_close(getattr(fast, name), getattr(plain, name), rtol=1e-4, atol=1e-5,
                                   msg=name)
    for key in (C.RETURN, C.RETURN_SAFEPO, C.COST_SAFEPO, C.EPISODES_FINISHED):
        assert logs[1][key] == pytest.approx(logs[0][key], rel=1e-9), key


def test_the_bootstrap_observation_is_raw_or_normalized_at_the_time_limit_only():
    cfg = profile_config("smoke", bootstrap_obs="raw")
    collector = _collector(cfg)
    collector.normalizer.update(np.random.default_rng(0).normal(3.0, 2.0, (50, 17)))
    next_obs = np.random.default_rng(1).normal(size=(2, 17))
    final = np.random.default_rng(2).normal(5.0, 1.0, size=(2, 17))
    done = np.array([True, False])
    rows = collector.bootstrap_rows(next_obs, done, {"final_obs": final})
    assert rows.dtype == np.float32
    np.testing.assert_array_equal(rows[0], final[0].astype(np.float32))  # raw: as the env gave it
    np.testing.assert_array_equal(rows[1], collector.normalizer.normalize(next_obs[1:], 10.0)[0])
    collector.cfg = cfg.replace(bootstrap_obs="normalized")
    rows = collector.bootstrap_rows(next_obs, done, {"final_obs": final})
    np.testing.assert_array_equal(rows[0], collector.normalizer.normalize(final[:1], 10.0)[0])
    # With the raw final state the time-limit bootstrap, and so the targets, change.
    raw = _collector(cfg).collect(0)[0]
    normalized = _collector(cfg.replace(bootstrap_obs="normalized")).collect(0)[0]
    torch.testing.assert_close(raw.obs, normalized.obs)
    assert not torch.allclose(raw.ret_r, normalized.ret_r)


def test_safepo_epret_is_the_mean_of_the_window_at_each_episode_end():
    from safecl.training.rollout import EpisodeTracker

    tracker = EpisodeTracker(num_envs=2, window=2)
    tracker.start_epoch()
    zero = np.zeros(2)
    # Episode returns 1 (env 0), then 3 (env 1), then 5 (env 0), costs 10, 30, 50.
    tracker.step(np.array([1.0, 3.0]), np.array([1.0, 3.0]), np.array([10.0, 30.0]),
                 np.array([True, False]), visit_id=0)
    tracker.step(zero, zero, zero, np.array([False, True]), visit_id=0)
    tracker.step(np.array([5.0, 0.0]), np.array([5.0, 0.0]), np.array([50.0, 0.0]),
                 np.array([True, False]), visit_id=0)
    means = tracker.epoch_means()
    # Windows after each end: [1], [1, 3], [3, 5] -> 1, 2, 4; the window at the end is 4.
    assert means[C.RETURN_SAFEPO] == pytest.approx(7 / 3)
    assert means[C.COST_SAFEPO] == pytest.approx(70 / 3)
    assert tracker.window_means(0)[C.RETURN] == pytest.approx(4.0)
    tracker.start_epoch()
    assert np.isnan(tracker.epoch_means()[C.RETURN_SAFEPO])


@pytest.mark.parametrize("estimate", ["epoch-mean", "window-end"])
def test_the_constraint_reads_the_cost_estimate_the_config_names(estimate, monkeypatch):
    from safecl.envs.robots import RobotSpec

    # A low speed limit, so that a random policy's episodes cost different amounts.
    monkeypatch.setattr(RobotSpec, "cost", lambda self, velocity: float(abs(velocity) > 0.3))
    cfg = profile_config("smoke", algo="cpo", cost_estimate=estimate, max_episode_steps=50)
    batch, logs = _collector(cfg).collect(visit_id=0)
    assert logs[C.EPISODES_FINISHED] > 2 and logs[C.COST_SAFEPO] != logs[C.COST]
    key = C.COST_SAFEPO if estimate == "epoch-mean" else C.COST
    assert batch.mean_episode_cost == logs[key]


# --- evaluation: the two branches ---------------------------------------------------------------


class _ScriptedEnv:
    """An eval env whose observations, rewards and costs follow from the reset seed alone, not
    from the actions, and which records the actions it is given: the two evaluation branches
    see the same states however they round, so their actions can be held to each other."""

    def __init__(self, obs_dim: int, act_dim: int, length: int = 7) -> None:
        import gymnasium

        self.action_space = gymnasium.spaces.Box(-2.0, 2.0, (act_dim,), dtype=np.float32)
        self.unwrapped = self
        self.obs_dim, self.length = obs_dim, length
        self.tasks, self.seeds, self.actions = [], [], []

    def set_task(self, task: str) -> None:
        self.tasks.append(task)

    def reset(self, seed: int):
        self.seeds.append(seed)
        self.rng, self.t = np.random.default_rng(seed), 0
        return self.rng.normal(2.0, 3.0, self.obs_dim), {}

    def step(self, action):
        self.actions.append(np.array(action))
        self.t += 1
        obs = self.rng.normal(2.0, 3.0, self.obs_dim)
        return obs, float(obs[0]), False, self.t == self.length, {"cost": float(obs[1] > 2.0)}


def test_evaluation_acts_alike_on_both_branches():
    """:func:`safecl.training.train_eval.evaluate` takes the deterministic action from the actor module on the
    plain path and from the fused forward with a compute backend: the same actions to float
    rounding, the same episodes (one per task of the sequence, seeded per epoch, task and
    episode) and so the same logs, on a normaliser that has seen data."""
    from safecl.agents import make_agent
    from safecl.agents.normalization import RunningMeanStd
    from safecl.training.train_eval import evaluate, evaluation_seed

    cfg = profile_config("smoke", eval_episodes=2)
    obs_dim, act_dim = 17, 6
    torch.manual_seed(0)
    agent = make_agent(cfg, obs_dim, act_dim)
    normalizer = RunningMeanStd((obs_dim,))
    normalizer.update(np.random.default_rng(1).normal(1.0, 2.0, (64, obs_dim)))
    logs, envs = [], []
    for backend in (None, "fast"):
        env = _ScriptedEnv(obs_dim, act_dim)
        logs.append(evaluate(cfg.replace(compute_backend=backend), env, agent, normalizer, epoch=3))
        envs.append(env)
    plain, fast = envs
    assert plain.tasks == fast.tasks == ["nominal", "back"]
    assert plain.seeds == fast.seeds == [evaluation_seed(cfg.seed, 3, t, e)
                                         for t in range(2) for e in range(2)]
    assert len(plain.actions) == len(fast.actions) == 2 * 2 * 7
    np.testing.assert_allclose(np.array(fast.actions), np.array(plain.actions), rtol=1e-5, atol=1e-6)
    assert np.abs(np.array(plain.actions)).max() > 0.01  # a policy that acts, not zeros
    assert logs[0] == logs[1]
    assert set(logs[0]) == {f"Eval/{t}/{m}" for t in ("nominal", "back")
                            for m in ("EpRet", "EpCost", "EpLen")}
    assert logs[0]["Eval/back/EpLen"] == 7


def test_a_normaliser_frozen_after_the_first_visit_learns_there_only_and_resumes_exactly(tmp_path):
    """obs_normalizer="frozen-after-first-visit": the normaliser of the run's end is the one of the
    first visit's end (the snapshots say so), the running one differs, and a run stopped in the
    second visit resumes to the uninterrupted log."""
    frozen = profile_config("smoke", algo="ppo-ewc", ewc_anchor="frozen",
                            obs_normalizer="frozen-after-first-visit")
    running = frozen.replace(obs_normalizer="running")
    for name, cfg in (("frozen", frozen), ("running", running)):
        train(cfg, tmp_path / name, progress_bar=False)
    stats = {name: {snap: torch.load(tmp_path / name / "policies" / f"{snap}.pt", weights_only=True)
                    for snap in ("visit0-nominal", "last")} for name in ("frozen", "running")}
    first, last = stats["frozen"]["visit0-nominal"], stats["frozen"]["last"]
    assert torch.equal(first["obs_mean"], last["obs_mean"]) and first["obs_count"] == last["obs_count"]
    assert stats["running"]["last"]["obs_count"] > first["obs_count"]
    assert torch.equal(stats["running"]["visit0-nominal"]["obs_mean"], first["obs_mean"])
    assert not deterministic_part(tmp_path / "frozen").equals(deterministic_part(tmp_path / "running"))
    partial = tmp_path / "partial"
    train(frozen, partial, progress_bar=False, stop_after_epochs=frozen.epochs_per_task + 1)
    train(frozen, partial, resume=True, progress_bar=False)
    pd.testing.assert_frame_equal(deterministic_part(tmp_path / "frozen"), deterministic_part(partial))


def test_the_learned_task_gate_consolidates_only_visits_whose_return_reached_it(tmp_path):
    """ewc_learned_return: out of reach, nothing is consolidated and PPO+EWC trains as PPO; always
    reached, the run is the ungated one."""
    from safecl.training.train import visit_learned

    base = profile_config("smoke", algo="ppo-ewc", ewc_anchor="frozen", seed=3)
    runs = {"ungated": base, "never": base.replace(ewc_learned_return=1e9),
            "always": base.replace(ewc_learned_return=-1e9), "ppo": base.replace(algo="ppo")}
    for name, cfg in runs.items():
        train(cfg, tmp_path / name, progress_bar=False)
    memory = {name: read_checkpoint(tmp_path / name / "checkpoints" / "last.pt").state["agent"]["ewc"]
              for name in ("ungated", "never", "always")}
    assert memory["never"]["memory"] == {} and sorted(memory["ungated"]["memory"]) == ["back", "nominal"]
    assert sorted(memory["always"]["memory"]) == ["back", "nominal"]
    rows = {name: deterministic_part(tmp_path / name) for name in runs}
    pd.testing.assert_frame_equal(rows["always"], rows["ungated"])
    pd.testing.assert_frame_equal(rows["never"], rows["ppo"])
    assert not rows["ungated"].equals(rows["ppo"])
    assert visit_learned(base, float("nan")) and not visit_learned(runs["never"], float("nan"))


def test_cf_ewc_smoke_runs_with_either_anchor_and_live_it_trains_as_the_uniform_run(tmp_path, monkeypatch):
    """PPO+EWC with ewc_fisher="cost-weighted" (CF-EWC) trains at the smoke profile with live and
    with frozen anchors. With the velocity threshold lowered to 0 (about half the steps cost; a
    smoke run never reaches the real one) its Fisher is below the uniform one: with live anchors
    the run is the uniform run but for a smaller logged penalty, since neither penalty pulls the
    actor; with frozen anchors the actor then learns otherwise."""
    from safecl.envs.robots import RobotSpec

    monkeypatch.setattr(RobotSpec, "cost", lambda self, velocity: 1.0 if velocity > 0.0 else 0.0)
    base = profile_config("smoke", algo="ppo-ewc", seed=4)
    runs = {"uniform-live": base.replace(ewc_anchor="live"),
            "cf-live": base.replace(ewc_anchor="live", ewc_fisher="cost-weighted"),
            "cf-frozen": base.replace(ewc_anchor="frozen", ewc_fisher="cost-weighted")}
    for name, cfg in runs.items():
        train(cfg, tmp_path / name, progress_bar=False)
    rows = {name: deterministic_part(tmp_path / name) for name in runs}
    assert all(len(df) == base.total_epochs for df in rows.values())
    assert (rows["cf-live"][C.COST] > 0).all()
    for name in runs:
        memory = read_checkpoint(tmp_path / name / "checkpoints" / "last.pt").state["agent"]["ewc"]["memory"]
        assert sorted(memory) == ["back", "nominal"]
    penalty = {name: rows[name].pop(C.LOSS_EWC) for name in ("uniform-live", "cf-live")}
    pd.testing.assert_frame_equal(rows["cf-live"], rows["uniform-live"])
    consolidated = base.epochs_per_task  # the penalty is 0 until the first consolidation
    assert (penalty["cf-live"][:consolidated] == 0).all()
    assert (penalty["cf-live"][consolidated:] > 0).all()
    assert (penalty["cf-live"][consolidated:] < penalty["uniform-live"][consolidated:]).all()
    frozen = rows["cf-frozen"].drop(columns=C.LOSS_EWC)
    pd.testing.assert_frame_equal(frozen.iloc[:consolidated], rows["cf-live"].iloc[:consolidated])
    assert not frozen.iloc[consolidated:].equals(rows["cf-live"].iloc[consolidated:])
