"""The EWC frontier study: its runs (the committed lambda runs reused, the new points forked from
lambda 0) and its choice rule on hand-made finals."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from safecl.studies import ewc_frontier as F
from safecl.studies import working_ewc as W


def test_the_runs_reuse_the_lambda_study_and_fork_every_new_point_from_lambda_zero():
    specs = F.frontier_runs("paper")
    assert len({s.hash for s in specs}) == len(specs)  # each run once
    committed = {s.hash for s in W.lambda_runs("paper")}
    assert committed <= {s.hash for s in specs}
    new = [s for s in specs if s.hash not in committed]
    # per seed: today's 7 below 0.5 (0 included), 7 anchored (0 included), 7 std-free (its 0 shared)
    assert len(new) == 3 * 21
    sources = new[:3]
    assert [s.config.seed for s in sources] == [0, 1, 2]
    assert all(s.config.ewc_lambda == 0.0 and s.config.keep_checkpoint == 49 and s.fork_from is None
               for s in sources)
    for spec in new[3:]:
        assert spec.fork_from is not None and spec.fork_from.config.seed == spec.config.seed
        assert spec.fork_from.hash == sources[spec.config.seed].hash
        assert spec.config.tasks == ("nominal", "back") and spec.config.eval_every == 1
        assert spec.config.ewc_anchor == "frozen" and spec.group == "lambda"
    anchored = [s for s in new if s.config.obs_normalizer == "frozen-after-first-visit"]
    std_free = [s for s in anchored if s.config.ewc_params == "mean"]
    assert len(anchored) == 3 * 14 and len(std_free) == 3 * 7
    assert all(s.config.ewc_lambda > 0 for s in std_free)


def test_the_reference_runs_are_cpo_on_the_controls_protocol_and_seeds():
    control = {s.config.seed: s for s in F.frontier_runs("paper") if F.point_of(s.config.to_dict()) == F.CONTROL}
    refs = F.reference_runs("paper")
    assert [(s.config.algo, s.config.seed) for s in refs] == [("cpo", 0), ("cpo", 1), ("cpo", 2)]
    for spec in refs:
        mine, theirs = spec.config, control[spec.config.seed].config
        for field in ("robot", "tasks", "steps_per_task", "eval_every", "max_episode_steps", "seed"):
            assert getattr(mine, field) == getattr(theirs, field), field
        assert spec.group == "lambda" and spec.fork_from is None
    assert not {s.hash for s in refs} & {s.hash for s in F.frontier_runs("paper")}
    with pytest.raises(ValueError, match="no point"):  # the rule never reads them as a point
        F.point_of(refs[0].config.to_dict())


def test_every_run_names_its_point():
    seen = {}
    for spec in F.frontier_runs("paper", seeds=(0,)):
        arm, lam = F.point_of(spec.config.to_dict())
        seen.setdefault(arm, set()).add(lam)
        assert spec.config.ewc_lambda == lam
    assert seen["today"] == set(F.get_arm("today").lambdas)
    assert seen["normaliser-anchored"] == set(F.get_arm("normaliser-anchored").lambdas)
    assert seen["normaliser-anchored-std-free"] == set(F.get_arm("normaliser-anchored-std-free").lambdas) - {0.0}
    old = {"algo": "ppo-ewc", "ewc_lambda": 5.0, "seed": 0}  # a config.json written before the options existed
    assert F.point_of(old) == ("today", 5.0)
    with pytest.raises(ValueError, match="no point"):
        F.point_of({"algo": "ppo-ewc", "ewc_lambda": 1.0, "ewc_params": "mean"})


def _finals(points):
    """One row per (arm, lambda, seed) from {(arm, lambda): [(retention, plasticity) per seed]}."""
    return pd.DataFrame([{"arm": arm, "lambda": lam, "seed": seed, "retention": r, "plasticity": p}
                         for (arm, lam), values in points.items()
                         for seed, (r, p) in enumerate(values)])


def test_the_rule_never_picks_a_frozen_actor_and_may_answer_no_ewc():
    control = [(1000, 3000), (1200, 3200), (1100, 3100)]  # plasticity 3100: the bar is 2790
    frozen = [(2900, 500), (2800, 400), (3000, 450)]      # remembers all, learns nothing
    middle = [(1800, 2900), (2000, 2800), (1900, 2850)]   # plasticity 2850 >= 2790: eligible
    weak = [(2500, 2600), (2600, 2700), (2400, 2500)]     # 2600 < 2790: not eligible
    out = F.choose_point(_finals({F.CONTROL: control, ("normaliser-anchored", 100.0): frozen,
                                  ("today", 0.01): middle, ("today", 0.1): weak}))
    assert out["bar"] == pytest.approx(0.9 * 3100)
    assert out["choice"] == ("today", 0.01) and out["runner_up"] == F.CONTROL
    assert out["eligible"] == [("today", 0.01), F.CONTROL]
    # paired by seed: 800, 800, 800
    assert out["margin"] == pytest.approx(800) and out["over_control"] == pytest.approx(800)
    assert out["margin_ci"] == pytest.approx((800, 800))
    assert not out["table"].loc[("normaliser-anchored", 100.0), "eligible"]
    alone = F.choose_point(_finals({F.CONTROL: control, ("today", 0.1): weak}))
    assert alone["choice"] == F.CONTROL and alone["runner_up"] is None  # "no EWC"
    with pytest.raises(ValueError, match="control"):
        F.choose_point(_finals({("today", 0.1): weak}))


def test_the_control_is_eligible_even_when_its_plasticity_is_negative():
    out = F.choose_point(_finals({F.CONTROL: [(10, -200), (20, -100), (30, -300)],
                                  ("today", 1.0): [(500, -230), (400, -240), (450, -250)]}))
    assert out["bar"] == pytest.approx(-220) and out["choice"] == F.CONTROL


def test_the_margins_get_no_interval_below_three_shared_seeds():
    control = [(1000, 3000), (1200, 3200)]
    middle = [(1800, 2900), (2100, 2800)]  # two seeds: margins 800 and 900
    out = F.choose_point(_finals({F.CONTROL: control, ("today", 0.01): middle}))
    assert out["choice"] == ("today", 0.01) and out["margin"] == pytest.approx(850)
    assert all(math.isnan(v) for v in out["margin_ci"] + out["over_control_ci"])
