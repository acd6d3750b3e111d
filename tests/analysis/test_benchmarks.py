"""The Performance chapter's readings of the committed benchmark files."""

import math

from safecl.analysis import benchmarks


def test_pass_counts_range_over_the_ppo_runs_of_both_sides():
    doc = {"after": {"halfcheetah": {"safe-ewc": {"passes_mean_measured": 15.3, "passes_mean_run": 8.48},
                                     "cpo": {"passes_mean_measured": 1.0, "passes_mean_run": math.nan}},
                     "ant": {"safe-ewc": {"passes_mean_measured": 8.45, "passes_mean_run": 8.37}}},
           "before": {"halfcheetah": {"safe-ewc": {"passes_mean_measured": 26.8, "passes_mean_run": 8.48}}}}
    # CPO's one trust-region step is no PPO pass: it is left out
    assert benchmarks.pass_counts(doc) == {"measured": (8.45, 26.8), "run": (8.37, 8.48)}
    assert benchmarks.pass_counts({"after": {"ant": {"cpo": doc["after"]["halfcheetah"]["cpo"]}}}) == {}


def test_the_committed_benchmark_has_pass_counts():
    path = benchmarks.latest_benchmark()
    assert path is not None
    counts = benchmarks.pass_counts(benchmarks.load_benchmark(path))
    assert counts["measured"][0] <= counts["measured"][1] and 1 < counts["run"][0] <= counts["run"][1] < 40


def test_the_video_frame_table_reads_a_results_file(tmp_path):
    import json

    doc = {"machine": {"cpu": "a CPU", "cores": 2}, "frames": 10, "default_map": 4096,
           "video_map": 1024, "made_at": "2026-12-22T03:50:00",
           "rows": [{"robot": "ant", "width": 240, "height": 180, "ms_default_map": 40.0,
                     "ms_video_map": 20.0, "mean_grey_difference": 0.125}]}
    (tmp_path / "2026-12-22-2core-video-frames.json").write_text(json.dumps(doc))
    (tmp_path / "2026-12-21-2core-video-frames.json").write_text("{}")  # older: not read
    path = benchmarks.latest_video_frames(tmp_path)
    table, caption = benchmarks.video_frames_table(path)
    row = table.loc[("ant", "240 x 180")]
    assert row["ms/frame, 4096 map"] == 40.0 and row["ratio"] == 0.5
    assert row["mean difference (grey levels)"] == 0.12
    assert "median of 10 frames" in caption and path.name in caption
    assert benchmarks.latest_video_frames(tmp_path / "none") is None


def test_the_seed_batch_table_reads_a_results_file_and_the_figure_draws_it(tmp_path):
    import json

    import matplotlib

    matplotlib.use("Agg")
    from safecl.reporting.diagnostic_plots import plot_seed_batch_times

    rows = []
    for seeds, hours in ((1, 0.44), (4, 0.30)):
        rows.append({"agent": "hc-ppo", "robot": "halfcheetah", "seeds": seeds, "compute_backend": "compiled",
                     "seconds_per_epoch_per_seed": {"total": hours * 9, "env": 2.0, "inference": 0.6,
                                                    "update": hours * 9 - 2.6},
                     "total_range": [hours * 9 - 0.1, hours * 9 + 0.2], "run_hours_per_seed": hours,
                     "peak_mib_per_seed": 500 / seeds, "floor_run_hours": 0.12, "times_floor": hours / 0.12,
                     "vs_single": hours / 0.44, "update_vs_single": (hours * 9 - 2.6) / (0.44 * 9 - 2.6)})
    path = tmp_path / "2027-01-01-2core-seed-batch.json"
    path.write_text(json.dumps({"machine": {"cpu": "X", "cores": 2}, "load_before": [0.1, 0, 0],
                                "load_after": [0.3, 0, 0], "epochs_per_task": 3, "repeats": 3, "rows": rows}))
    assert benchmarks.latest_seed_batch(tmp_path) == path
    table, caption = benchmarks.seed_batch_table(path)
    row = table.loc[("HalfCheetah PPO", 4)]
    assert row["run-hours per seed"] == "0.300 (0.289 to 0.322)"
    assert row["time vs 1 a process"] == "0.682" and row["times the floor"] == "2.50"
    assert "median of 3 repeats" in caption and "load average 0.1 before and 0.3 after" in caption
    ax = plot_seed_batch_times(rows, benchmarks.SEED_BATCH_AGENTS, benchmarks.SEED_BATCH_ALGOS)
    assert [line.get_label() for line in ax.get_lines()][:1] == ["HalfCheetah PPO"]
    assert list(ax.get_lines()[0].get_ydata()) == [0.44, 0.30]
    verdict, = benchmarks.seed_batch_verdicts(path)
    # 0.30 / 0.44 = 0.682 of the time; update (2.7 - 2.6) / (3.96 - 2.6) = 0.0735; memory 500 -> 125
    assert verdict == ("HalfCheetah PPO: at S = 4 a seed takes 0.682 of its time alone and its update 0.0735 of "
                       "the update's; memory per seed 500 to 125 MiB; 3.67 times the floor alone, 2.50 at S = 4.")
    # the aims that name hc-ppo or every agent: the update 0.0735 <= 0.4, the floor 2.50 <= 2.5
    assert benchmarks.seed_batch_aims(path) == [
        "The update's time per seed, against one run per process: at most 0.4; measured HalfCheetah PPO "
        "0.0735 at S = 4: met.",
        "HalfCheetah PPO's time per seed, in times the single-core floor: at most 2.5; measured HalfCheetah PPO "
        "2.50 at S = 4: met."]
    drifted = json.loads(path.read_text())
    drifted["rows"] += [{**row, "agent": "hc-working-ewc", "floor_run_hours": 0.2} for row in drifted["rows"]]
    path.write_text(json.dumps(drifted))
    *_, drift = benchmarks.seed_batch_verdicts(path)
    assert drift.startswith("The halfcheetah floor, measured before each agent's points, moved from 0.120 to 0.200")
