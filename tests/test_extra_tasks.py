"""Tasks declared as data (``TrainConfig.extra_tasks``): checked, hashed when set, and trainable."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from safecl import columns as C
from safecl.config import TrainConfig, parse_override, profile_config
from safecl.identity import config_hash
from safecl.extra_tasks import EDIT_KEYS

WEAK_MOTOR = {"weak_motor": [{"field": "actuator_gear", "names": ["bthigh", "fthigh"], "scale": 0.5}]}


def test_edit_keys_are_the_fields_of_model_edit():
    from safecl.envs.faults import ModelEdit

    assert EDIT_KEYS == tuple(f.name for f in dataclasses.fields(ModelEdit))


def test_extra_tasks_join_the_valid_tasks_and_the_hash_only_when_set():
    plain = profile_config("smoke")
    assert plain.extra_tasks is None and "extra_tasks" not in plain.env_kwargs()
    custom = profile_config("smoke", tasks=("nominal", "weak_motor"), extra_tasks=WEAK_MOTOR)
    assert config_hash(custom) != config_hash(custom.replace(extra_tasks={
        "weak_motor": [{"field": "actuator_gear", "names": ["bthigh"], "scale": 0.5}]}))
    assert custom.env_kwargs()["extra_tasks"] == WEAK_MOTOR
    again = TrainConfig.from_dict(json.loads(json.dumps(custom.to_dict())))
    assert again == custom and config_hash(again) == config_hash(custom)
    hash(custom)  # still usable as a key
    # one normal form: a single name, defaults written out or not, give one config and one hash
    loose = custom.replace(extra_tasks={"weak_motor": {"field": "actuator_gear", "subtree": False,
                                                       "names": ["bthigh", "fthigh"], "scale": 0.5}})
    assert loose == custom and config_hash(loose) == config_hash(custom)
    key, value = parse_override("extra_tasks=" + json.dumps(WEAK_MOTOR))
    assert (key, value) == ("extra_tasks", WEAK_MOTOR)
    with pytest.raises(ValueError, match="config field 'tasks': unknown task 'weak_motor'"):
        profile_config("smoke", tasks=("nominal", "weak_motor"))


@pytest.mark.parametrize("bad, message", [
    ([], "must be a non-empty object"),
    ({"back": WEAK_MOTOR["weak_motor"]}, "'back' is built in"),
    ({"a,b": WEAK_MOTOR["weak_motor"]}, "without commas"),
    ({"weak": []}, "non-empty list of edits"),
    ({"weak": [{"field": "actuator_gear", "names": ["bthigh"]}]}, "exactly one of 'scale' and 'set_to'"),
    ({"weak": [{"field": "actuator_gear", "names": [], "scale": 0.5}]}, "'names' must be"),
    ({"weak": [{"field": "gear", "names": ["bthigh"], "scale": 0.5}]}, "'field' must name"),
    ({"weak": [{"field": "actuator_gear", "names": ["bthigh"], "scale": "half"}]}, "'scale' must be"),
    ({"weak": [{"field": "actuator_gear", "names": ["bthigh"], "factor": 0.5}]}, "unknown key"),
    ({"weak": [{"field": "geom_rgba", "names": ["bthigh"], "set_to": 0, "column": -1}]}, "'column'"),
])
def test_bad_extra_tasks_fail_in_one_line_naming_the_field(bad, message):
    with pytest.raises(ValueError, match=message) as exc:
        profile_config("smoke", extra_tasks=bad)
    assert str(exc.value).startswith("config field 'extra_tasks': ") and "\n" not in str(exc.value)


def test_a_smoke_run_trains_on_a_fault_declared_as_data(tmp_path):
    from safecl.envs import make_env
    from safecl.acting.evaluate import evaluate_policy
    from safecl.acting.policy import load_policy
    from safecl.runfolder import read_run_config
    from safecl.training.train import train

    cfg = profile_config("smoke", tasks=("nominal", "weak_motor", "nominal"), steps_per_task=400,
                         extra_tasks=WEAK_MOTOR)
    train(cfg, tmp_path / "run", progress_bar=False)
    df = pd.read_csv(tmp_path / "run" / "progress.csv")
    assert df[C.TASK_NAME].tolist() == ["nominal", "weak_motor", "nominal"]
    assert df["Eval/weak_motor/EpRet"].notna().any()
    assert read_run_config(tmp_path / "run").extra_tasks == WEAK_MOTOR  # config.json, hash checked
    # the policy snapshot carries the task, so it can be evaluated where it was trained
    policy = load_policy(tmp_path / "run")
    env = make_env("halfcheetah", "weak_motor", **policy.env_kwargs())
    nominal = make_env("halfcheetah", "nominal")
    gear, nominal_gear = env.unwrapped.model.actuator_gear[:, 0], nominal.unwrapped.model.actuator_gear[:, 0]
    np.testing.assert_allclose(gear[[0, 3]], 0.5 * nominal_gear[[0, 3]])
    np.testing.assert_array_equal(np.delete(gear, [0, 3]), np.delete(nominal_gear, [0, 3]))
    result = evaluate_policy(policy, episodes=1, progress_bar=False)
    assert list(result.episodes) == ["nominal", "back", "front", "weak_motor"]


def test_an_element_the_model_lacks_fails_naming_the_task():
    from safecl.envs import make_env

    with pytest.raises(ValueError, match="task 'weak': .*no actuator named 'wing'"):
        make_env("halfcheetah", "weak", extra_tasks={
            "weak": [{"field": "actuator_gear", "names": ["wing"], "scale": 0.5}]})
