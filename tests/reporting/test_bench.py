"""``safecl bench`` runs end to end on a tiny profile and reports what it promises (no timings
are asserted: they depend on the machine and its load)."""

from __future__ import annotations

import json
import math

import pytest

from safecl.reporting.bench import format_table, raw_env_rate, run_bench
from safecl.cli import main
from safecl.config import profile_config

KEYS = ("raw_steps_per_s", "train_steps_per_s", "ratio_to_raw", "est_8M_minutes", "peak_rss_mb",
        "rollout_steps_per_s", "update_s_per_epoch", "update_s_per_pass", "fisher_s", "eval_s",
        "run_steps_per_s", "run_ratio_to_raw", "load_avg_before", "processes")


def test_raw_rate_of_two_processes_is_positive():
    assert raw_env_rate("halfcheetah", processes=2, steps=300) > 0


@pytest.mark.slow
def test_bench_cli_prints_the_table_and_writes_the_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--robot", "halfcheetah", "--algo", "safe-ewc,cpo", "--epochs", "2",
                 "--profile", "smoke", "--compute", "fast", "--processes", "2",
                 "--raw-steps", "300", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "raw/s" in printed and "8M min" in printed and "cpo" in printed
    results = json.loads(out.read_text())
    assert set(results) == {"halfcheetah"} and set(results["halfcheetah"]) == {"safe-ewc", "cpo"}
    for algo, r in results["halfcheetah"].items():
        assert set(KEYS) <= set(r), algo
        for key in ("raw_steps_per_s", "train_steps_per_s", "est_8M_minutes", "peak_rss_mb"):
            assert r[key] > 0 and math.isfinite(r[key]), (algo, key)
        assert r["ratio_to_raw"] == pytest.approx(r["train_steps_per_s"] / r["raw_steps_per_s"])
        assert r["processes"] == 2 and r["cores"] == 2 and r["epochs"] == 2
        phases = r["breakdown_s_per_epoch"]
        assert set(phases) == {"physics", "inference", "buffer", "update", "fisher", "evaluation",
                               "logging"}
        cfg = profile_config("smoke", algo=algo)  # the estimate is startup + epochs x breakdown
        est_s = r["est_8M_minutes"] * 60 * cfg.total_steps / 8_000_000
        assert r["startup_s"] + cfg.total_epochs * sum(phases.values()) == pytest.approx(est_s)
        assert phases["physics"] == r["env_s_per_epoch"] > 0
    assert results["halfcheetah"]["safe-ewc"]["fisher_s"] > 0  # EWC: a Fisher was timed
    assert results["halfcheetah"]["cpo"]["fisher_s"] == 0 and math.isnan(
        results["halfcheetah"]["cpo"]["update_s_per_pass"])  # CPO: one step per epoch


@pytest.mark.slow
def test_plain_in_process_baseline_runs():
    results = run_bench(["halfcheetah"], ["ppo"], epochs=1, backend="plain", processes=None,
                        profile="smoke", raw_steps=300)
    r = results["halfcheetah"]["ppo"]
    assert r["compute_backend"] == "plain" and r["processes"] is None and r["cores"] == 1
    table = format_table(results, markdown=True)
    assert table.startswith("| robot | algo |") and "| halfcheetah | ppo |" in table


def test_bench_rejects_bad_arguments(capsys):
    for argv in (["bench", "--epochs", "0"], ["bench", "--robot", "hopper", "--epochs", "1"],
                 ["bench", "--processes", "-1"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2, argv
