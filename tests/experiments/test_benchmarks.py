"""The Performance chapter's readings of the committed benchmark files."""

import math

from safecl.experiments import benchmarks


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
