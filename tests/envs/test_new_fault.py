"""The README's recipe for a new fault, followed: data on the command line, no code; the run
trains on it at the smoke scale, and its environment differs from the nominal one in the field
the fault names, on the elements it names, and nowhere else, until it switches back, bit for bit."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pandas as pd

from envtest_helpers import differing_arrays, model_arrays
from safecl import columns as C
from safecl.cli import main

README = Path(__file__).resolve().parents[2] / "README.md"

# The recipe's two settings, as the README writes them.
FAULT = """extra_tasks='{"weak_motor": [{"field": "actuator_gear", "names": ["bthigh"], "scale": 0.5}]}'"""
TASKS = "tasks=nominal,weak_motor"


def test_the_readme_gives_these_settings():
    text = " ".join(README.read_text().split())
    assert f"--set {FAULT} --set {TASKS}" in text


def test_a_fault_given_as_data_trains_and_is_applied_and_undone_bit_for_bit(tmp_path, capsys):
    from safecl.acting.policy import load_policy
    from safecl.envs import make_env
    from safecl.runfolder import read_run_config

    out = tmp_path / "run"
    args = ["train", "--profile", "smoke", "--algo", "ppo", "--out", str(out), "--no-progress",
            "--set", "steps_per_task=400"]
    for setting in (FAULT, TASKS):
        args += ["--set", shlex.split(setting)[0]]  # what the shell passes on
    assert main(args) == 0
    assert "finished after 2/2 epochs" in capsys.readouterr().out
    log = pd.read_csv(out / "progress.csv")
    assert log[C.TASK_NAME].tolist() == ["nominal", "weak_motor"]
    assert log["Eval/weak_motor/EpRet"].notna().iloc[-1]
    fault = json.loads(shlex.split(FAULT)[0].split("=", 1)[1])
    assert read_run_config(out).extra_tasks == fault  # in config.json, part of the run's name

    # the environment the run's policy is evaluated in: the fault's field on its elements only
    env = make_env("halfcheetah", "nominal", **load_policy(out).env_kwargs())
    try:
        model = env.unwrapped.model
        nominal = model_arrays(model)
        env.unwrapped.set_task("weak_motor")
        faulted = model_arrays(model)
        # and actuator_acc0, the acceleration of a unit control, which MuJoCo derives from the gear
        assert differing_arrays(nominal, faulted) == ["actuator_acc0", "actuator_gear"]
        motor = model.actuator("bthigh").id
        for name, where in (("actuator_gear", [[motor, 0]]), ("actuator_acc0", [[motor]])):
            assert np.argwhere(nominal[name] != faulted[name]).tolist() == where, name
        assert faulted["actuator_gear"][motor, 0] == 0.5 * nominal["actuator_gear"][motor, 0]
        env.unwrapped.set_task("nominal")
        assert differing_arrays(nominal, model_arrays(model)) == []
    finally:
        env.close()
