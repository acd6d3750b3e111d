"""Fork an unfinished run into a run of another config, where the change cannot have mattered yet.

Some fields cannot change anything a run computes before its first task visit ends. The EWC
penalty is zero until the agent consolidates, at the last epoch ``E`` of the first visit and
after that epoch's update, and it first pulls in epoch ``E + 1``; so the EWC anchor and lambda
(:data:`FORKABLE_FIELDS`) change nothing in epochs 1 .. ``E`` (the consolidation gate,
``ewc_learned_return``, and the Fisher's sample weights, ``ewc_fisher``, nothing in epochs
1 .. ``E - 1``), and an agent with EWC computes
what its twin without EWC computes (:func:`safecl.algorithms.ewc_twin`: PPO-Lag and PPO-Lag+EWC)
until the first consolidation, in epochs 1 .. ``E - 1``. A checkpoint taken up to there is also
the checkpoint the other config would have written, bit for bit. :func:`fork_run` copies such a
run into the folder of the other config (its own hash): the log up to the checkpoint, the
checkpoint re-keyed to the new hash with its EWC state made the other config's, the policy
snapshots, and a ``config.json`` that records where the epochs came from (``forked_from``).
Resuming the fork then trains on as the other config. The tests in
``tests/grid/test_fork.py`` hold forks resumed against the same runs trained from scratch.
A finished run can be a source too, from a checkpoint it kept
(:attr:`~safecl.config.TrainConfig.keep_checkpoint`).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from safecl.agents.ewc import covered
from safecl.algorithms import ewc_twin, uses_ewc
from safecl.config import TrainConfig
from safecl.identity import (
    CHANGE_THE_FIRST_CONSOLIDATION, INERT_IN_FIRST_VISIT, LOGGING_FIELDS, SPEED_FIELDS, config_hash,
)
from safecl.runfolder import (
    RunFolder,
    SafeclError,
    atomic_write_bytes,
    atomic_write_text,
    encode_checkpoint,
    kept_checkpoint_path,
    lock_run_folder,
    read_checkpoint,
    read_run_config,
    run_config_document,
    run_sittings,
    sittings_before,
    split_log,
    write_status,
)

FORKABLE_FIELDS = (*INERT_IN_FIRST_VISIT, "ewc_lambda", *CHANGE_THE_FIRST_CONSOLIDATION)
"""The fields a fork may change up to the end of the first visit (epoch ``E``): the EWC penalty's
settings, which act only through the penalty, first applied in epoch ``E + 1``."""


def fork_run(source: str | Path, target: str | Path, cfg: TrainConfig,
             checkpoint: str | Path | None = None) -> Path:
    """Copy the run ``source`` at its checkpoint into the new folder ``target`` as a run of ``cfg``.

    ``checkpoint``: the source's checkpoint to fork from, by default ``checkpoints/last.pt`` (a
    kept one, :func:`~safecl.runfolder.kept_checkpoint_path`, for a source that went on). Refused,
    with nothing written, when ``cfg`` differs from the source's config in a field other than
    :data:`FORKABLE_FIELDS` and the algorithm's EWC twin (speed and logging fields aside), when
    the checkpoint lies past the first task visit (past its epoch before the last when EWC is
    added: the source has not consolidated), or when ``target`` exists.
    """
    source, target = Path(source), Path(target)
    old = read_run_config(source)
    origin, staging = RunFolder(source), RunFolder(target.with_name(target.name + ".tmp"))
    ignored = {*SPEED_FIELDS, *LOGGING_FIELDS}
    before = old.to_dict()
    changed = sorted(k for k, v in cfg.to_dict().items() if k not in ignored and before[k] != v)
    if not changed:
        raise ValueError(f"{source} already is a run of this config: nothing to fork")
    allowed = set(FORKABLE_FIELDS) | ({"algo"} if cfg.algo == ewc_twin(old.algo) else set())
    if not set(changed) <= allowed:
        raise ValueError(f"cannot fork {source}: {sorted(set(changed) - allowed)} change what its "
                         f"epochs computed (only {sorted(FORKABLE_FIELDS)} may differ, and the "
                         f"algorithm {old.algo!r} may become {ewc_twin(old.algo)!r})")
    if target.exists():
        raise FileExistsError(f"{target} exists; fork into a new folder")
    adds_ewc = uses_ewc(cfg.algo) and not uses_ewc(old.algo)
    before_consolidation = adds_ewc or bool(set(changed) & set(CHANGE_THE_FIRST_CONSOLIDATION))
    last_epoch = old.epochs_per_task - (1 if before_consolidation else 0)
    ckpt_path = Path(checkpoint) if checkpoint is not None else origin.checkpoint_path
    with lock_run_folder(source):
        ckpt = read_checkpoint(ckpt_path)
        if ckpt.state.get("config_hash") != config_hash(old):
            raise ValueError(f"cannot fork {source}: {ckpt_path} is not a checkpoint of this run")
        if (old.ewc_params == "mean" and cfg.ewc_params == "all" and ckpt.state["agent"].get("ewc")
                and ckpt.state["agent"]["ewc"]["memory"]):
            raise ValueError(f"cannot fork {source}: its EWC memory holds no log-std Fisher "
                             "(ewc_params 'mean'), which 'all' needs")
        if ckpt.epoch > last_epoch:
            where = ("the epoch before the first consolidation" if before_consolidation
                     else "the first task visit")
            raise ValueError(f"cannot fork {source}: its checkpoint is at epoch {ckpt.epoch}, past "
                             f"{where} (epoch {last_epoch}), where {changed} start to matter")
        # A format-1 checkpoint holds no copy of the log: its rows come from progress.csv.
        lines, rows = split_log(ckpt.log_text) if ckpt.log_text is not None else origin.log()
        if rows < ckpt.epoch or (ckpt.log_text is not None and rows != ckpt.epoch):
            raise ValueError(f"cannot fork {source}: its log holds {rows} rows for epoch {ckpt.epoch}")
        lines = lines[: ckpt.epoch + 1]
        if staging.path.exists():
            shutil.rmtree(staging.path)
        staging.checkpoints_dir.mkdir(parents=True)
        if origin.policies_dir.is_dir():
            shutil.copytree(origin.policies_dir, staging.policies_dir)
        document = run_config_document(cfg)
        document["forked_from"] = {
            "config_hash": config_hash(old), "epoch": ckpt.epoch, "fields": changed,
            "git_commit": origin.document().get("git_commit"),
        }
        atomic_write_text(staging.config_path, json.dumps(document, indent=2))
        atomic_write_text(staging.progress_path, "".join(lines))
        agent = {**ckpt.state["agent"], "ewc": _ewc_state(ckpt.state["agent"].get("ewc"), cfg)}
        state = {**ckpt.state, "agent": agent, "config_hash": config_hash(cfg),
                 "progress_csv": "".join(lines)}
        atomic_write_bytes(staging.checkpoint_path, encode_checkpoint(state))
        write_status(staging.path, "running", ckpt.epoch, cfg.total_epochs,
                     sittings_before(run_sittings(source), ckpt.epoch))
        staging.path.rename(target)
    return target


def _ewc_state(old: dict | None, cfg: TrainConfig) -> dict | None:
    """The agent's EWC state (:meth:`safecl.agents.ewc.EWC.state_dict`) as ``cfg`` has it: none
    without EWC, else the source's memory (empty when it had no EWC) under ``cfg``'s lambda, its
    Fisher as ``cfg``'s coverage stores it (:func:`~safecl.agents.ewc.covered`)."""
    if not uses_ewc(cfg.algo):
        return None
    memory = old["memory"] if old else {}
    return {"strength": float(cfg.ewc_lambda),
            "memory": {task: {**entry, "fisher": covered(entry["fisher"], cfg.ewc_params)}
                       for task, entry in memory.items()}}


def fork_spec(spec, results: str | Path) -> str | None:
    """Before the grid starts ``spec`` (a :class:`~safecl.grid.specs.RunSpec`) afresh: fork
    it from ``spec.fork_from``'s kept checkpoint, where that exists. Returns a line saying what
    was done (None when nothing was: a folder already there, no source or no kept checkpoint); a
    fork refused leaves nothing behind, and the run starts from scratch."""
    source = spec.fork_from
    target = spec.folder(results)
    if source is None or source.config.keep_checkpoint is None or target.exists():
        return None
    kept = kept_checkpoint_path(source.folder(results), source.config.keep_checkpoint)
    if not kept.exists():
        return None
    try:
        fork_run(source.folder(results), target, spec.config, kept)
    except (ValueError, OSError, SafeclError) as exc:
        return f"{spec.name}: not forked from {source.name} ({exc}); it starts from scratch"
    return f"{spec.name}: forked from {source.name} at epoch {source.config.keep_checkpoint}"
