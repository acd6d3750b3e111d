"""The validation comparison: hand-computed z and Welch statistics, the folder layout, the figure,
and the runner's skip-or-resume bookkeeping."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.analysis import validation as V


def _run(ret, cost=None, **extra):
    n = len(ret)
    df = pd.DataFrame({C.RETURN_SAFEPO: ret, C.COST_SAFEPO: cost or [0.0] * n,
                       C.RETURN: ret, C.COST: cost or [0.0] * n,
                       C.TOTAL_STEPS: np.arange(1, n + 1) * 20_000.0, **extra})
    return M.Run(progress=df)


def test_parity_table_by_hand():
    ours = {("halfcheetah", "cpo"): [_run([0, 10.0]), _run([0, 14.0])]}
    # The authors' logs carry Metrics/EpRet; their mean 20, sample std 10 at epoch 2.
    theirs = {("halfcheetah", "cpo"): [M.Run(progress=pd.DataFrame({C.RETURN: [0, v]}))
                                       for v in (10.0, 20.0, 30.0)]}
    table = V.parity_table(ours, theirs, "return", epochs=(2, 3))
    assert len(table) == 1  # epoch 3 exists on neither side
    row = table.iloc[0]
    assert row["ours"] == 12.0 and row["ours std"] == pytest.approx(np.sqrt(8))
    assert row["authors"] == 20.0 and row["authors std"] == 10.0
    assert row["z"] == pytest.approx(-0.8) and row["within"]
    # Welch: t = (12 - 20) / sqrt(8/2 + 100/3); df by Welch-Satterthwaite.
    v1, v2 = 8 / 2, 100 / 3
    assert row["welch t"] == pytest.approx(-8 / np.sqrt(v1 + v2))
    assert row["welch df"] == pytest.approx((v1 + v2) ** 2 / (v1**2 / 1 + v2**2 / 2))
    far = V.parity_table({("halfcheetah", "cpo"): [_run([0, 50.0])]}, theirs, "return", (2,))
    assert far.iloc[0]["z"] == pytest.approx(3.0) and not far.iloc[0]["within"]
    # The authors' seeds all equal: within only if ours is equal too.
    same = {("halfcheetah", "cpo"): [M.Run(progress=pd.DataFrame({C.RETURN: [40.0]})) for _ in range(5)]}
    assert V.parity_table({("halfcheetah", "cpo"): [_run([40.0])]}, same, "return", (1,)).iloc[0]["within"]
    assert not V.parity_table({("halfcheetah", "cpo"): [_run([39.0])]}, same, "return", (1,)).iloc[0]["within"]


def _write_run(folder, cfg, epochs):
    from safecl.runfolder import run_config_document

    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(run_config_document(cfg)))
    _run([float(e) for e in range(1, epochs + 1)]).progress.to_csv(folder / "progress.csv", index=False)


def test_load_validation_runs_takes_the_paper_runs_by_config_and_cuts_them_to_the_epochs(tmp_path):
    from safecl.config import profile_config

    for robot, algo, seed in (("ant", "cpo", 0), ("ant", "cpo", 1), ("halfcheetah", "ppo-ewc", 0)):
        cfg = profile_config("paper", robot=robot, algo=algo, seed=seed)
        _write_run(V.run_folder(tmp_path, cfg), cfg, epochs=60)
    on_its_way = profile_config("paper", robot="ant", algo="cpo", seed=3)  # 30 of 50 epochs
    _write_run(V.run_folder(tmp_path, on_its_way), on_its_way, epochs=30)
    just_started = profile_config("paper", robot="ant", algo="cpo", seed=4)  # its log still empty
    folder = V.run_folder(tmp_path, just_started)
    _write_run(folder, just_started, epochs=1)
    (folder / "progress.csv").write_text("")  # and no status.json yet
    part_way = profile_config("paper", robot="ant", algo="cpo", seed=5)  # 60 rows, its status at 40
    folder = V.run_folder(tmp_path, part_way)
    _write_run(folder, part_way, epochs=60)
    (folder / "status.json").write_text(json.dumps({"state": "running", "epoch": 40, "total_epochs": 400}))
    # Beside them: a lambda-study run and an ablation, which are not the paper's runs.
    lam = profile_config("paper", robot="halfcheetah", algo="ppo-ewc", seed=0,
                         tasks=("nominal", "back"), eval_every=1)
    _write_run(tmp_path / "lambda" / "x", lam, epochs=60)
    ablation = profile_config("paper", robot="ant", algo="cpo", seed=0,
                              trust_region_kl_reduction="sum")
    _write_run(tmp_path / "ablation" / "ant" / "cpo" / "seed0", ablation, epochs=20)

    # A run with the other EWC anchors: the same first visit (50 epochs), another run after it.
    frozen = profile_config("paper", robot="halfcheetah", algo="ppo-ewc", seed=1, ewc_anchor="frozen")
    _write_run(tmp_path / "frozen" / "seed1", frozen, epochs=60)

    runs = V.load_validation_runs(tmp_path, epochs=50)
    assert sorted(runs) == [("ant", "cpo"), ("halfcheetah", "ppo-ewc")]
    assert len(runs[("ant", "cpo")]) == 2 and len(runs[("halfcheetah", "ppo-ewc")]) == 2
    assert len(V.load_validation_runs(tmp_path, epochs=60)[("halfcheetah", "ppo-ewc")]) == 1
    assert all(len(r.progress) == 50 for rs in runs.values() for r in rs)
    only = V.load_validation_runs(tmp_path, overrides={"trust_region_kl_reduction": "sum"}, epochs=20)
    assert list(only) == [("ant", "cpo")] and len(only[("ant", "cpo")][0].progress) == 20
    assert V.load_validation_runs(tmp_path, overrides={"trust_region_kl_reduction": "sum"}) == {}


def test_run_folder_is_the_study_grids_folder(tmp_path):
    from safecl.config import profile_config
    from safecl.grid.specs import study_specs

    cfg = profile_config("paper", robot="ant", algo="safe-ewc", seed=2)
    assert V.run_folder(tmp_path, cfg) == study_specs("paper", ["ant"], ["safe-ewc"], [2])[0].folder(tmp_path)


def test_validation_figure_has_a_row_per_agent_and_a_panel_per_quantity():
    from safecl.reporting.diagnostic_plots import plot_validation

    ours = {"cpo": [_run([1.0, 2.0], **{C.KL: [0.01, 0.01], C.POLICY_STD: [1.0, 0.9]})]}
    theirs = {"cpo": [M.Run(progress=pd.DataFrame({C.RETURN: [0, 1.0], C.COST: [0, 0.0],
                                                   C.TOTAL_STEPS: [2e4, 4e4], C.KL: [0.0, 0.0]}))
                      for _ in range(2)]}
    fig = plot_validation(ours, theirs, epochs=2)
    assert len(fig.axes) == 4
    assert len(fig.axes[0].lines) == 3  # the authors' mean, our seed, our mean
    assert len(fig.axes[3].lines) == 2  # policy std: ours only


def test_runner_skips_done_runs_and_rejects_bad_values(tmp_path, capsys):
    from safecl.config import profile_config

    folder = V.run_folder(tmp_path, profile_config("paper", robot="halfcheetah", algo="cpo", seed=0))
    folder.mkdir(parents=True)
    (folder / "status.json").write_text(json.dumps({"state": "running", "epoch": 3, "total_epochs": 400}))
    assert V.main(["--robots", "halfcheetah", "--algos", "cpo", "--seeds", "0", "--epochs", "3",
                   "--out", str(tmp_path)]) == 0
    assert "3 epochs already" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        V.main(["--robots", "walker", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        V.main(["--set", "init=xavier", "--out", str(tmp_path)])


def test_runner_batches_seeds_only_where_their_folders_hold_the_same_epochs(tmp_path):
    from safecl.config import profile_config

    cfgs = [profile_config("paper", robot="halfcheetah", algo=algo, seed=seed)
            for algo in ("ppo", "cpo") for seed in range(4)]
    for cfg, epochs in ((cfgs[1], 2), (cfgs[2], 2), (cfgs[3], 5)):  # ppo seeds 1, 2 part-way, 3 done
        folder = V.run_folder(tmp_path, cfg)
        folder.mkdir(parents=True)
        (folder / "status.json").write_text(json.dumps({"state": "running", "epoch": epochs, "total_epochs": 400}))
    groups = V.validation_batches(cfgs, tmp_path, epochs=5, seeds_per_process=3)
    assert [[(c.algo, c.seed) for c in g] for g in groups] == [
        [("ppo", 0)], [("ppo", 1), ("ppo", 2)], [("ppo", 3)],   # 0 fresh, 1-2 at epoch 2, 3 finished
        [("cpo", 0), ("cpo", 1), ("cpo", 2)], [("cpo", 3)]]      # at most 3, never across algorithms
    assert [len(g) for g in V.validation_batches(cfgs, tmp_path, 5, 1)] == [1] * 8
    with pytest.raises(SystemExit):
        V.main(["--seeds-per-process", "0", "--out", str(tmp_path)])


def test_gap_table_tells_a_real_gap_from_chance():
    def runs(values):
        return [M.Run(progress=pd.DataFrame({V.QUANTITIES["return"][0]: [v] * 50,
                                             V.QUANTITIES["return"][1]: [v] * 50})) for v in values]

    apart = V.gap_table(runs([100, 110, 90, 105, 95]), runs([200, 210, 190, 205, 195]))
    assert list(apart["epoch"]) == list(V.CHECK_EPOCHS)
    assert apart["difference"].tolist() == [-100.0] * 5 and apart["beyond_chance"].all()
    assert V.gap_is_real(apart)
    row = apart.iloc[0]
    # Welch: both sample variances 62.5 over 5 seeds: t = -100 / sqrt(2 * 12.5) = -20, df = 8
    assert row["welch t"] == pytest.approx(-20.0) and row["welch df"] == pytest.approx(8.0)
    overlapping = V.gap_table(runs([100, 300, 50, 250, 150]), runs([120, 280, 60, 260, 170]))
    assert not overlapping["beyond_chance"].any() and not V.gap_is_real(overlapping)
    assert not V.gap_is_real(V.gap_table(runs([1]), runs([2, 3])))  # too few seeds: no rows
    assert V.gap_table(runs([100, 110]), runs([200, 210, 190, 205, 195])).empty  # fewer than 3
    shown = V.gap_display(apart).iloc[0]
    assert shown["ours, mean ± std (seeds)"] == "100 ± 8 (5)" and shown["beyond chance"] == "yes"
    assert shown["Welch t (df)"] == "-20.00 (8.0)" and shown["difference [95% interval]"].startswith("-100 [")
    named = V.gap_display(apart, ("batched", "one per process")).iloc[0]
    assert named["batched, mean ± std (seeds)"] == "100 ± 8 (5)"
    assert named["one per process, mean ± std (seeds)"] == "200 ± 8 (5)"


def test_batched_seeds_are_those_whose_every_sitting_was_in_a_batch(tmp_path):
    def run(seed, sittings):
        folder = tmp_path / f"s{seed}"
        folder.mkdir()
        (folder / "status.json").write_text(json.dumps(
            {"state": "running", "epoch": 5, "total_epochs": 400, "sittings": sittings}))
        return M.Run(progress=pd.DataFrame(), config={"seed": seed}, path=folder)

    batch = {"from_epoch": 0, "seed_batch": [5, 6]}
    runs = [run(6, [batch]), run(5, [batch, {"from_epoch": 3, "seed_batch": [5, 6]}]),
            run(7, [batch, {"from_epoch": 3}]),  # resumed alone: not batched throughout
            run(8, []), M.Run(progress=pd.DataFrame(), config={"seed": 9})]
    assert V.batched_seeds(runs) == [5, 6]


def test_gap_table_reads_our_column_on_both_sides_when_both_are_ours():
    ours_col, their_col = V.QUANTITIES["return"]

    def runs(values, other):  # our SafePO-style column holds the values, the other column another number
        return [M.Run(progress=pd.DataFrame({ours_col: [v] * 50, their_col: [other] * 50})) for v in values]

    a, b = runs([100, 110, 90, 105, 95], 0.0), runs([100, 110, 90, 105, 95], 500.0)
    assert V.gap_table(a, b, theirs_are_ours=True)["difference"].tolist() == [0.0] * 5
    assert V.gap_table(a, b)["difference"].tolist() == [-400.0] * 5  # b read as the authors' runs
