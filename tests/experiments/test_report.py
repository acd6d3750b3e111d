"""What the notebooks call: parameter checks, scale captions, the lambda pick, phase timings."""

import numpy as np
import pandas as pd
import pytest

from safecl import metrics as M
from safecl.experiments import report
from safecl.experiments.grid import lambda_specs, study_specs


def test_notebook_parameter_errors_name_the_parameter():
    report.check_notebook_parameters("smoke", "ant", seeds=([0, 1], list))
    with pytest.raises(ValueError, match="parameter 'profile'"):
        report.check_notebook_parameters("huge")
    with pytest.raises(ValueError, match="parameter 'robot'"):
        report.check_notebook_parameters("smoke", "hopper")
    with pytest.raises(TypeError, match="parameter 'max_parallel' must be int"):
        report.check_notebook_parameters("smoke", max_parallel=("2", int))


def test_scale_caption_states_profile_steps_and_seeds():
    text = str(report.study_scale(study_specs("quick", robots=("ant",)), "quick"))
    assert "profile quick" in text and "8 tasks x 20,000 steps" in text
    assert "160,000 environment steps per run" in text and "2 seed(s) (0, 1)" in text


def _lambda_run(nominal_final, back_final, epochs=3):
    n = 2 * epochs
    df = pd.DataFrame({
        "Metrics/EpRet": np.zeros(n), "Metrics/EpCost": np.zeros(n),
        "Train/Epoch": np.arange(1, n + 1), "Train/TotalSteps": 400 * np.arange(1, n + 1),
        "Task/Name": ["nominal"] * epochs + ["back"] * epochs,
        "Eval/nominal/EpRet": np.linspace(0, nominal_final, n),
        "Eval/back/EpRet": np.linspace(0, back_final, n),
    })
    cfg = {"tasks": ["nominal", "back"], "steps_per_task": 400 * epochs, "steps_per_epoch": 400,
           "schedule": {"tasks": ["nominal", "back"], "steps_per_task": 400 * epochs}}
    return M.Run(progress=df, config=cfg, name="x")


def test_pick_lambda_takes_the_best_worst_case():
    runs = {0.5: _lambda_run(100, 1000), 10.0: _lambda_run(800, 700), 100.0: _lambda_run(1000, 50)}
    assert report.pick_lambda(runs) == 10.0


def test_phase_timings_split_an_epoch():
    df = pd.DataFrame({"Time/Env": [1.0, 1.0], "Time/Inference": [0.5, 0.5], "Time/Update": [2.0, 4.0],
                       "Time/Fisher": [0.0, 0.2], "Time/Eval": [0.0, 1.0], "Time/Total": [4.0, 7.0]})
    t = report.phase_timings({"ppo-ewc": [M.Run(progress=df)]})
    assert t.loc["ppo-ewc", "update"] == 3.0
    assert t.loc["ppo-ewc", "logging + other"] == pytest.approx(5.5 - 1 - 0.5 - 3 - 0.1 - 0.5)


def test_lambda_study_specs_use_the_cache_layout(tmp_path):
    specs = lambda_specs("smoke")
    assert report.load_lambda_runs(specs, tmp_path) == {}
    assert report.load_runs(study_specs("smoke"), tmp_path) == {}


def test_against_published_compares_the_same_epoch():
    def run(ret, cost):
        return M.Run(progress=pd.DataFrame({"Metrics/EpRet": ret, "Metrics/EpCost": cost}))

    ours = {"cpo": run([1.0, 2.0, 3.0], [0.0, 1.0, 2.0])}
    published = {"cpo": [run([0, 10, 99], [0, 4, 9]), run([0, 20, 99], [0, 6, 9])]}
    table = report.against_published(ours, published, epochs=2)
    row = table.loc["CPO"]
    assert row["return (safecl)"] == 2.0 and row["return (published mean)"] == 15.0
    assert row["return (published std)"] == 5.0 and row["cost (published mean)"] == 5.0
    from safecl.plots import plot_against_published

    fig = plot_against_published(ours, published, epochs=2)
    assert len(fig.axes) == 2 and len(fig.axes[0].lines) == 2


def test_ensure_runs_without_training_names_what_is_missing(tmp_path):
    specs = study_specs("smoke", robots=("ant",), algos=("cpo", "ppo-lag"))
    summary = report.ensure_runs(specs, tmp_path, train=False)
    assert summary.startswith("0 finished") and "ant/cpo/seed0" in summary
    assert not any(tmp_path.iterdir())  # nothing was trained or created
