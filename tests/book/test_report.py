"""What the notebooks call: scale captions, the lambda pick, phase timings."""

import pandas as pd
import pytest

from safecl import columns as C
from safecl import metrics as M
from safecl.analysis import benchmarks
from safecl.book import report
from safecl.grid.specs import lambda_specs, study_specs
from safecl.paths import project_root

ROOT = project_root()


def test_scale_caption_states_profile_steps_and_seeds():
    text = str(report.study_scale(study_specs("quick", robots=("ant",)), "quick"))
    assert "profile quick" in text and "8 tasks x 20,000 steps" in text
    assert "160,000 environment steps per run" in text and "2 seed(s) (0, 1)" in text


def test_phase_timings_split_an_epoch():
    df = pd.DataFrame({C.TIME_ENV: [1.0, 1.0], C.TIME_INFERENCE: [0.5, 0.5], C.TIME_UPDATE: [2.0, 4.0],
                       C.TIME_FISHER: [0.0, 0.2], C.TIME_EVAL: [0.0, 1.0], C.TIME_TOTAL: [4.0, 7.0]})
    t = report.phase_timings({"ppo-ewc": [M.Run(progress=df)]})
    assert t.loc["ppo-ewc", "update"] == 3.0
    assert t.loc["ppo-ewc", "logging + other"] == pytest.approx(5.5 - 1 - 0.5 - 3 - 0.1 - 0.5)


def test_a_results_folder_without_runs_loads_none(tmp_path):
    assert report.load_runs(lambda_specs("smoke"), tmp_path) == {}
    assert report.load_runs(study_specs("smoke"), tmp_path) == {}


def test_opening_a_study_without_training_trains_nothing_and_its_count_names_the_missing(tmp_path):
    from safecl.studies import open_study

    opened = open_study("paper", "smoke", tmp_path, robots=("ant",), algos=("cpo",))
    assert [s.name for s in opened.stages["study"]] == ["ant/cpo/seed0"]
    assert report.study_progress(opened.stages["study"], tmp_path).startswith("**0 of 1 runs finished.**")
    assert not any(tmp_path.iterdir())  # nothing was trained or created


def _bench_entry(robot, minutes, ratio, fisher=0.05, rss=900.0, cores=2):
    phases = {"physics": 2.0, "inference": 0.3, "buffer": 0.1, "update": 1.0, "fisher": 0.01,
              "evaluation": 0.02, "logging": 0.01}
    return {"cores": cores, "epochs": 20, "raw_steps_per_s": 9000.0, "train_steps_per_s": 4000.0,
            "ratio_to_raw": 0.44, "run_ratio_to_raw": ratio, "est_8M_minutes": minutes,
            "fisher_s": fisher, "peak_rss_mb": rss, "breakdown_s_per_epoch": phases}


def _bench_doc():
    return {
        "machine": {"cpu": "Test CPU", "cores": 2, "torch": "2.13.0", "mujoco": "3.0"},
        "before": {"ant": {"safe-ewc": {**_bench_entry("ant", 300.0, 0.1, cores=1), "epochs": 5}}},
        "after": {"ant": {"safe-ewc": _bench_entry("ant", 40.0, 0.61),
                          "cpo": _bench_entry("ant", 40.0, 0.55)},
                  "halfcheetah": {"safe-ewc": _bench_entry("halfcheetah", 12.0, 0.3, rss=1600.0)}},
    }


def test_benchmark_summary_checks_every_target_on_the_fast_path_only():
    table = benchmarks.benchmark_summary(_bench_doc())
    after, before = "fast, 2 cores", "plain, 1 core"
    assert table.loc[("ant safe-ewc", after), "met"]  # 40 <= 45 min and 61% >= 60%
    assert not table.loc[("ant cpo", after), "met"]  # 55% < 60%
    assert not table.loc[("halfcheetah safe-ewc", after), "met"]  # 1600 MB >= 1500 MB
    assert table.loc[("ant safe-ewc", before), "met"] is None
    assert table.loc[("ant safe-ewc", after), "target ratio"] == 0.6
    assert table.loc[("ant safe-ewc", before), "8M min"] == 300.0


def test_benchmark_breakdown_has_a_row_per_run_and_side(tmp_path):
    breakdown = benchmarks.benchmark_breakdown(_bench_doc())
    assert list(breakdown.index) == ["ant safe-ewc: plain", "ant safe-ewc: fast",
                                     "ant cpo: fast", "halfcheetah safe-ewc: fast"]
    assert breakdown.sum(axis=1).iloc[0] == pytest.approx(3.44)
    caption = benchmarks.benchmark_caption(_bench_doc(), tmp_path / "2026-01-01-2core.json")
    assert "2026-01-01-2core.json" in caption and "20 epochs" in caption and "5 epochs" in caption


def test_latest_benchmark_is_the_newest_file_and_a_file_without_after_is_refused(tmp_path):
    import json

    assert benchmarks.latest_benchmark(tmp_path) is None
    for name in ("2026-01-02-2core.json", "2025-12-31-16core.json", "notes.json"):
        (tmp_path / name).write_text(json.dumps(_bench_doc()))
    assert benchmarks.latest_benchmark(tmp_path).name == "2026-01-02-2core.json"
    assert benchmarks.load_benchmark(tmp_path / "2026-01-02-2core.json")["after"]
    (tmp_path / "9999-01-01-2core.json").write_text(json.dumps({"ant": {}}))
    with pytest.raises(ValueError, match="no 'after'"):
        benchmarks.load_benchmark(benchmarks.latest_benchmark(tmp_path))


def test_levers_table_keeps_the_settings_in_order(tmp_path):
    import json

    assert benchmarks.latest_levers(tmp_path) is None
    entry = _bench_entry("ant", 40.0, 0.5)
    entry.update(update_s_per_pass=0.1, rollout_steps_per_s=5000.0)
    doc = {"machine": {"cpu": "Test CPU", "cores": 2}, "robot": "ant", "algo": "safe-ewc",
           "epochs": 6, "settings": {"plain": {**entry, "est_8M_minutes": 100.0},
                                     "compiled, processes=2": entry}}
    (tmp_path / "2026-01-01-2core-levers.json").write_text(json.dumps(doc))
    (tmp_path / "2026-01-01-2core.json").write_text(json.dumps(_bench_doc()))
    path = benchmarks.latest_levers(tmp_path)
    assert path.name == "2026-01-01-2core-levers.json"
    assert benchmarks.latest_benchmark(tmp_path).name == "2026-01-01-2core.json"  # not the levers
    table, caption = benchmarks.levers_table(path)
    assert list(table.index) == ["plain", "compiled, processes=2"]
    assert table.loc["plain", "8M-step run (min, est.)"] == 100.0
    assert "ant safe-ewc" in caption and "6 epochs" in caption


def test_benchmark_spread_of_repeated_runs():
    doc = _bench_doc()
    assert benchmarks.benchmark_spread(doc).empty
    runs = [_bench_entry("ant", m, ratio) for m, ratio in ((30.0, 0.5), (40.0, 0.62), (35.0, 0.55))]
    doc["after_repeats"] = {"ant": {"safe-ewc": runs}}
    spread = benchmarks.benchmark_spread(doc)
    row = spread.loc["ant safe-ewc"]
    assert row[("repeats", "")] == 3
    assert tuple(row["run ratio"]) == (0.5, 0.55, 0.62)  # lowest, median, highest
    assert tuple(row["8M min"]) == (30.0, 35.0, 40.0)


def test_shown_path_is_relative_to_the_repository(tmp_path):
    root = report.project_root()
    assert report.shown_path(root / "results" / "quick") == "results/quick"
    shown = report.shown_path(tmp_path / "elsewhere")
    assert shown == "<outside the repository>/elsewhere" and str(tmp_path) not in shown


def test_published_logs_dir_and_the_note_without_them(tmp_path, monkeypatch):
    from safecl import reference

    monkeypatch.setenv(reference.ENV_CACHE, str(tmp_path / "cache"))
    monkeypatch.setattr(reference, "candidates",
                        lambda explicit=None, source=reference.PUBLISHED: [("cache", reference.cache_dir(source))])
    assert report.published_logs_dir() is None
    note = report.published_logs_missing()
    assert "safecl reference fetch" in note and reference.ENV_MIRROR in note
    assert report.followup_logs_dir() is None
    note = report.followup_logs_missing()
    assert "safecl reference fetch --followup" in note and reference.ENV_FOLLOWUP_MIRROR in note


def test_an_unfinished_study_names_what_it_lacks_and_tables_use_the_finished_runs(tmp_path):
    from safecl.training.train import train

    specs = study_specs("smoke", robots=("halfcheetah",), algos=("ppo", "cpo", "ppo-ewc"))
    train(specs[0].config, specs[0].folder(tmp_path), progress_bar=False)
    train(specs[1].config, specs[1].folder(tmp_path), progress_bar=False, stop_after_epochs=1)
    text = report.study_progress(specs, tmp_path)
    total = specs[1].config.total_epochs
    assert text.startswith("**1 of 3 runs finished.**")
    assert f"halfcheetah/cpo/seed0 (1/{total} epochs)" in text and "Not started: 1 run (halfcheetah/ppo-ewc/seed0)" in text
    assert "Not started: 1 run (halfcheetah/ppo-ewc/seed0 and 0 more" not in text
    short = report.study_progress(specs, tmp_path, max_named=0)
    assert "Not started: 1 run ( and 1 more)" not in short and "Not started: 1 run" in short
    assert sorted(report.load_runs(specs, tmp_path)) == ["cpo", "ppo"]
    finished = report.load_runs(specs, tmp_path, finished_only=True)
    assert list(finished) == ["ppo"]
    assert report.seeds_used(finished) == "PPO seed 0"
    assert report.seeds_used({}) == "no finished runs"


def test_grid_layout_table_reads_the_benchmark(tmp_path):
    import json

    doc = {"made_at": "2026-12-15T04:16:08", "cores": 2, "window_s": 60.0, "warmup": 2,
           "seconds_per_epoch": {"parallel": {"ant/cpo": 6.0}, "single": {"ant/cpo": 4.0}},
           "study_hours": {"parallel": 8.2, "single": 10.1}}
    path = tmp_path / "2026-12-15-2core-grid-layout.json"
    path.write_text(json.dumps(doc))
    assert benchmarks.latest_grid_layout(tmp_path) == path
    table, caption = benchmarks.grid_layout_table(path)
    assert table.loc["ant/cpo", "study steps/s, 2 at once"] == round(2 * 20_000 / 6.0)
    assert table.loc["ant/cpo", "study steps/s, 1 at once"] == 5000
    assert "8.2 h with 2 runs at once" in caption and "10.1 h with one run at a time" in caption


def test_shown_path_is_relative_to_the_repository_around_the_working_folder(tmp_path, monkeypatch):
    # An installed safecl building another checkout's book: paths show relative to that checkout.
    checkout = tmp_path / "checkout"
    (checkout / "safecl").mkdir(parents=True)
    (checkout / "_config.yml").write_text("title: x\n")
    (checkout / "notebooks").mkdir()
    monkeypatch.chdir(checkout / "notebooks")
    assert report.shown_path("../results/smoke") == "results/smoke"
    assert report.shown_path(tmp_path / "elsewhere" / "runs") == "<outside the repository>/runs"
    assert report.shown_path(report.project_root() / "results" / "paper") == "results/paper"


def test_seeds_used_says_shared_seeds_once_and_others_per_agent():
    def runs(*seeds):
        return [M.Run(progress=pd.DataFrame(), config={"seed": s}) for s in seeds]

    assert report.seeds_used({"cpo": runs(0, 1), "ppo": runs(1, 0)}) == "seeds 0, 1 of every agent"
    assert report.seeds_used({"cpo": runs(0, 1), "ppo": runs(0)}) == "CPO seeds 0, 1; PPO seed 0"


def test_run_times_read_finished_runs_by_agent_and_tell_the_working_ewc_apart(tmp_path):
    import json

    def run(algo, seed, seconds, anchor="live", finished=True, seed_batch=None):
        folder = tmp_path / "study" / "halfcheetah" / algo / f"seed{seed}-abc{seed}{anchor[0]}"
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(json.dumps({"ewc_anchor": anchor}))
        (folder / "progress.csv").write_text(
            f"{C.EPOCH},{C.TIME_TOTAL}\n" + "".join(f"{e},{seconds / 2}\n" for e in (1, 2)))
        sitting = {"from_epoch": 0, **({"seed_batch": seed_batch} if seed_batch else {})}
        (folder / "status.json").write_text(json.dumps(
            {"state": "finished" if finished else "running", "epoch": 2, "total_epochs": 2, "format": 2,
             "sittings": [sitting]}))

    run("ppo-ewc", 0, 60.0)
    run("ppo-ewc", 1, 120.0, seed_batch=[1, 2])
    run("ppo-ewc", 0, 600.0, anchor="frozen")
    run("cpo", 0, 30.0, finished=False)  # unfinished: left out
    times = report.run_times(tmp_path).set_index("agent")
    assert sorted(times.index) == ["PPO+EWC", "PPO+EWC (working EWC)"]
    assert times.loc["PPO+EWC", "runs"] == 2 and times.loc["PPO+EWC", "minutes per run"] == "1.0 to 2.0"
    assert times.loc["PPO+EWC", "in seed batches"] == 1
    assert times.loc["PPO+EWC (working EWC)", "in seed batches"] == 0
    assert times.loc["PPO+EWC (working EWC)", "minutes per run"] == "10.0 to 10.0"


def test_per_seed_metrics_are_every_runs_task_metrics_and_download_as_csv(tmp_path, monkeypatch):
    from safecl import metrics as M

    folder = next((ROOT / "results" / "paper" / "study" / "halfcheetah" / "cpo").glob("seed0-*"))
    run = M.load_run(folder, name="cpo seed 0")
    frame = report.per_seed_metrics({"CPO": [run]})
    for convention in ("paper", "clean"):
        expected = M.task_metrics(run, convention=convention)
        got = frame[frame["convention"] == convention]
        assert len(got) == sum(len(v) for v in expected.values())
        row = got[(got["task"] == "back") & (got["metric"] == "total_cost")].iloc[0]
        assert row["value"] == expected["back"]["total_cost"] and row["seed"] == 0 and row["algo"] == "cpo"
    monkeypatch.setattr(report, "project_root", lambda: tmp_path)
    link = report.download(frame, "t-per-seed", "The runs")
    written = tmp_path / "book" / "generated" / "media" / "data" / "t-per-seed.csv"
    assert link == f"[The runs (CSV, {len(frame):,} rows)](../../data/t-per-seed.csv)"
    assert pd.read_csv(written).shape == frame.shape
