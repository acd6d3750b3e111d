"""Fork an unfinished run into a run of another config, where the change cannot have mattered yet.

Some fields cannot change anything a run computes before its first task visit ends. The EWC
penalty is zero until the agent consolidates, at the last epoch of the first visit and after
that epoch's update, so :attr:`~safecl.config.TrainConfig.ewc_anchor` changes nothing in epochs
1 .. ``epochs_per_task``: a checkpoint taken up to there is also the checkpoint that a run with the
other anchor would have written, bit for bit. :func:`fork_run` copies such a run into the folder
of the other config (its own hash): the log up to the checkpoint, the checkpoint re-keyed to the
new hash, the policy snapshots, and a ``config.json`` that records where the epochs came from
(``forked_from``). Resuming the fork then trains on as the other config. The test
``tests/experiments/test_fork.py`` holds a fork resumed against the same run trained from scratch.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from safecl.config import TrainConfig
from safecl.identity import INERT_IN_FIRST_VISIT, LOGGING_FIELDS, SPEED_FIELDS, config_hash
from safecl.runfolder import (
    atomic_write_bytes,
    atomic_write_text,
    encode_checkpoint,
    lock_run_folder,
    read_checkpoint,
    read_json_object,
    read_log,
    read_run_config,
    run_config_document,
    split_log,
    write_status,
)


def fork_run(source: str | Path, target: str | Path, cfg: TrainConfig) -> Path:
    """Copy the unfinished run ``source`` into the new folder ``target`` as a run of ``cfg``.

    Refused, with nothing written, when ``cfg`` differs from the source's config in a field not
    in :data:`~safecl.identity.INERT_IN_FIRST_VISIT` (speed and logging fields aside), when the
    source's checkpoint lies past its first task visit, or when ``target`` exists.
    """
    source, target = Path(source), Path(target)
    old = read_run_config(source)
    ignored = {*SPEED_FIELDS, *LOGGING_FIELDS}
    before = old.to_dict()
    changed = sorted(k for k, v in cfg.to_dict().items() if k not in ignored and before[k] != v)
    if not changed:
        raise ValueError(f"{source} already is a run of this config: nothing to fork")
    if not set(changed) <= set(INERT_IN_FIRST_VISIT):
        raise ValueError(f"cannot fork {source}: {sorted(set(changed) - set(INERT_IN_FIRST_VISIT))} "
                         f"change what its epochs computed (only {sorted(INERT_IN_FIRST_VISIT)} may differ)")
    if target.exists():
        raise FileExistsError(f"{target} exists; fork into a new folder")
    with lock_run_folder(source):
        ckpt = read_checkpoint(source / "checkpoints" / "last.pt")
        if ckpt.epoch > old.epochs_per_task:
            raise ValueError(f"cannot fork {source}: its checkpoint is at epoch {ckpt.epoch}, past the "
                             f"first task visit (epoch {old.epochs_per_task}), where {changed} start to matter")
        # A format-1 checkpoint holds no copy of the log: its rows come from progress.csv.
        lines, rows = split_log(ckpt.log_text) if ckpt.log_text is not None else read_log(source / "progress.csv")
        if rows < ckpt.epoch or (ckpt.log_text is not None and rows != ckpt.epoch):
            raise ValueError(f"cannot fork {source}: its log holds {rows} rows for epoch {ckpt.epoch}")
        lines = lines[: ckpt.epoch + 1]
        staging = target.with_name(target.name + ".tmp")
        if staging.exists():
            shutil.rmtree(staging)
        (staging / "checkpoints").mkdir(parents=True)
        if (source / "policies").is_dir():
            shutil.copytree(source / "policies", staging / "policies")
        document = run_config_document(cfg)
        document["forked_from"] = {
            "config_hash": config_hash(old), "epoch": ckpt.epoch, "fields": changed,
            "git_commit": read_json_object(source / "config.json").get("git_commit"),
        }
        atomic_write_text(staging / "config.json", json.dumps(document, indent=2))
        atomic_write_text(staging / "progress.csv", "".join(lines))
        state = {**ckpt.state, "config_hash": config_hash(cfg), "progress_csv": "".join(lines)}
        atomic_write_bytes(staging / "checkpoints" / "last.pt", encode_checkpoint(state))
        write_status(staging, "running", ckpt.epoch, cfg.total_epochs)
        staging.rename(target)
    return target
