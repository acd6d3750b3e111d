"""Plasticity from a log: the policy std at the first anchor and at the end, the update KL and
PPO's passes before and after the first task visit, against values computed by hand; and the
bound the penalty puts on the log-std, by hand and against the real surrogate and penalty."""

from __future__ import annotations

import math

import pandas as pd
import pytest
import torch

from safecl import columns as C
from safecl.agents.buffer import standardize
from safecl.agents.ewc import EWC
from safecl.agents.networks import GaussianActor
from safecl.metrics import Run, log_std_reach, plasticity, plasticity_table, strength_for_reach


def _run(std, kl, passes, per_task=2, seed=0):
    log = pd.DataFrame({C.POLICY_STD: std, C.KL: kl, C.STOP_ITER: passes})
    config = {"seed": seed, "steps_per_epoch": 10, "schedule": {"steps_per_task": 10 * per_task}}
    return Run(progress=log, config=config, name=f"toy seed{seed}")


def test_a_run_read_before_and_after_its_first_visit():
    # first visit: epochs 1-2; after it: epochs 3-5
    run = _run(std=[1.0, 0.8, 0.79, 0.78, 0.7], kl=[0.02, 0.04, 0.01, 0.0, 0.02],
               passes=[3, 5, 40, 40, 10])
    got = plasticity(run)
    assert got["std_first_anchor"] == 0.8
    assert got["std_end"] == 0.7
    assert got["kl_first_visit"] == pytest.approx(0.03)
    assert got["kl_after"] == pytest.approx(0.01)
    assert got["passes_after"] == pytest.approx(30.0)


def test_a_run_still_in_its_first_visit_has_nothing_after_it():
    got = plasticity(_run(std=[1.0, 0.8], kl=[0.02, 0.04], passes=[3, 5]))
    assert got["std_first_anchor"] == 0.8 and got["kl_first_visit"] == pytest.approx(0.03)
    assert all(math.isnan(got[k]) for k in ("std_end", "kl_after", "passes_after"))
    short = plasticity(_run(std=[1.0], kl=[0.02], passes=[3]))
    assert math.isnan(short["std_first_anchor"])


def test_a_run_without_its_task_length_is_refused():
    run = Run(progress=pd.DataFrame({C.POLICY_STD: [1.0], C.KL: [0.0], C.STOP_ITER: [1]}), name="bare")
    with pytest.raises(ValueError, match="how many epochs a task has"):
        plasticity(run)


def test_the_table_averages_each_label_over_its_runs_in_the_order_given():
    a0 = _run(std=[1.0, 0.8, 0.6], kl=[0.0, 0.0, 0.02], passes=[1, 1, 2])
    a1 = _run(std=[1.0, 0.6, 0.4], kl=[0.0, 0.0, 0.04], passes=[1, 1, 4], seed=1)
    b = _run(std=[1.0, 0.5], kl=[0.0, 0.0], passes=[1, 1])
    table = plasticity_table({"stiff": [b], "agent": [a0, a1], "none": []})
    assert list(table["agent"]) == ["stiff", "agent"]
    row = table.set_index("agent").loc["agent"]
    assert row["std_first_anchor"] == pytest.approx(0.7) and row["std_end"] == pytest.approx(0.5)
    assert row["kl_after"] == pytest.approx(0.03) and row["passes_after"] == pytest.approx(3.0)
    assert row["seeds"] == 2
    assert math.isnan(table.set_index("agent").loc["stiff", "kl_after"])


def test_the_log_std_reach_against_values_by_hand():
    assert log_std_reach(5.0) == pytest.approx(math.sqrt(2) / 20)  # 0.0707
    assert log_std_reach(0.5, anchors=3) == pytest.approx(math.sqrt(2) / 6)
    assert strength_for_reach(1.37) == pytest.approx(0.2581, abs=1e-4)
    assert strength_for_reach(log_std_reach(2.5, anchors=2), anchors=2) == pytest.approx(2.5)
    with pytest.raises(ValueError, match="lambda > 0"):
        log_std_reach(0.0)
    with pytest.raises(ValueError, match="move > 0"):
        strength_for_reach(-1.0)


@pytest.mark.parametrize("beyond, pulled_back", [(1.05, True), (0.95, False)])
def test_past_the_reach_the_penalty_wins_against_the_worst_advantages(beyond, pulled_back):
    """The real surrogate at ratio 1 and the real penalty, with the advantages that push the
    log-std hardest away from its anchor (normalised like a batch's): past the reach the summed
    gradient still pulls back; just inside it, those advantages can hold it away."""
    torch.manual_seed(0)
    strength, n = 5.0, 200_000
    actor = GaussianActor(obs_dim=3, act_dim=1, hidden_sizes=(8,))
    obs = torch.randn(n, 3)
    with torch.no_grad():
        anchor = actor.log_std.detach().clone()
        actor.log_std += beyond * log_std_reach(strength)  # moved away, upwards
        z = torch.randn(n, 1)
        act = actor.mean(obs) + actor.log_std.exp() * z
        logp_old = actor.log_prob(obs, act)
    fisher = {name: torch.zeros_like(p) for name, p in actor.named_parameters()}
    fisher["log_std"] = torch.full_like(actor.log_std, 2.0)  # a Gaussian's log-std, whatever the policy
    ewc = EWC(strength, anchor="frozen")
    ewc.memory["nominal"] = {"fisher": fisher, "params": {**{k: p.detach().clone() for k, p in actor.named_parameters()},
                                                           "log_std": anchor}}
    adv = standardize((z**2 - 1).squeeze(-1))  # the advantages that reward a wider policy most
    ratio = torch.exp(actor.log_prob(obs, act) - logp_old)
    loss = -(ratio * adv).mean() + ewc.penalty(actor)
    loss.backward()
    assert (actor.log_std.grad.item() > 0) == pulled_back  # descent lowers it back towards the anchor
