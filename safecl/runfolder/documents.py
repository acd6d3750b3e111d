"""A run folder's two documents: ``config.json`` (the run's config and where it ran) and
``status.json`` (how far it got, and on which machines).

``config.json`` stores the config's hash beside its fields, so a file edited by hand is refused
(:func:`read_run_config`); :func:`load_run_config` reads it without that check. torch is
imported only to describe a run's machine and versions, when a run starts.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
from datetime import datetime, timezone
from dataclasses import fields
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safecl.config import TrainConfig
from safecl.identity import config_hash
from safecl.runfolder.checkpoint import CHECKPOINT_FORMAT
from safecl.runfolder.errors import CorruptFileError
from safecl.runfolder.files import CONFIG_NAME, STATUS_NAME, atomic_write_text, read_json_object


def run_status(run_dir: str | Path) -> dict[str, Any]:
    """``{"state": "finished"|"running"|"failed"|"missing", "epoch": k, ...}`` of a run folder.

    ``running`` means started and not finished: trained now, or stopped (SIGTERM, a crash) with a
    checkpoint at ``epoch`` to resume from; the file cannot tell which (``safecl grid --status``
    calls both "partial"). Absent, it reads ``{"state": "missing", "epoch": 0}``; one that cannot be
    read raises :class:`~safecl.runfolder.CorruptFileError`.
    """
    path = Path(run_dir) / STATUS_NAME
    if not path.exists():
        return {"state": "missing", "epoch": 0}
    doc = read_json_object(path)
    if doc.get("state") not in ("running", "finished", "failed") or not isinstance(doc.get("epoch"), int):
        raise CorruptFileError(path, "is not a run status (needs a state and an integer epoch)")
    return doc


def config_from_document(doc: dict, path: Path) -> TrainConfig:
    """The :class:`TrainConfig` of a ``config.json`` document (extra keys are its annotations)."""
    names = {f.name for f in fields(TrainConfig)}
    try:
        return TrainConfig.from_dict({k: v for k, v in doc.items() if k in names})
    except (TypeError, ValueError) as exc:
        raise CorruptFileError(path, f"does not hold a valid run config ({exc})") from None


def read_run_config(run_dir: str | Path) -> TrainConfig:
    """The config in ``config.json``, after checking that the file was not edited by hand."""
    path = Path(run_dir) / CONFIG_NAME
    doc = read_json_object(path)
    cfg = config_from_document(doc, path)
    stored = doc.get("config_hash")
    if stored is not None and stored != config_hash(cfg):
        raise CorruptFileError(
            path, f"was edited after the run started (its fields hash to {config_hash(cfg)}, it "
            f"records {stored})", "restore the original or start again with --overwrite")
    return cfg


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _versions() -> dict[str, str]:
    import gymnasium
    import mujoco
    import torch

    import safecl

    return {"python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "gymnasium": gymnasium.__version__,
            "mujoco": mujoco.__version__, "safecl": safecl.__version__}


def run_config_document(cfg: TrainConfig) -> dict[str, Any]:
    """The content of ``config.json``: the config plus what it implies and where it ran."""
    return {
        **cfg.to_dict(),
        "schedule": {"tasks": list(cfg.tasks), "steps_per_task": cfg.steps_per_task},
        "epochs_per_task": cfg.epochs_per_task,
        "total_epochs": cfg.total_epochs,
        "config_hash": config_hash(cfg),
        "versions": _versions(),
        "git_commit": _git_commit(),
    }


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The :class:`TrainConfig` stored in a run folder's ``config.json``."""
    path = Path(run_dir) / CONFIG_NAME
    return config_from_document(read_json_object(path), path)


def is_run_document(path: Path) -> bool:
    """True when ``path`` is a ``config.json`` written by :func:`safecl.training.train.train`."""
    try:
        doc = read_json_object(path)
        config_from_document(doc, path)
    except (OSError, CorruptFileError):
        return False
    return "config_hash" in doc


def this_machine() -> dict[str, Any]:
    """The machine this process trains on: its CPU model, cores, OS and torch's threads.

    Recorded per sitting because float rounding differs between CPUs (and between the kernels
    torch picks for them), and in MuJoCo's contact dynamics a rounding difference can grow into
    different episodes: the same config trained on two machines gives two trajectories.
    """
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            cpu = next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), cpu)
    except OSError:
        pass
    import torch

    return {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(),
            "torch_threads": torch.get_num_threads()}


def new_sitting(from_epoch: int, seed_batch: Sequence[int] | None = None) -> dict[str, Any]:
    """One sitting of a run: the epoch it starts from, when, on what machine and at what commit.
    A sitting's epochs are ``from_epoch`` up to the next sitting's ``from_epoch``. A run trained
    in a batch of seeds (:mod:`safecl.training.seed_batch`) records the batch's seeds
    (``seed_batch``): how it was computed, not what it is, so its config hash is its own."""
    sitting = {"from_epoch": from_epoch,
               "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
               "machine": this_machine(), "git_commit": _git_commit()}
    if seed_batch is not None:
        sitting["seed_batch"] = [int(seed) for seed in seed_batch]
    return sitting


def run_sittings(run_dir: str | Path) -> list[dict[str, Any]]:
    """The sittings ``status.json`` records, oldest first: none for a run from before they were
    recorded (8f211eb) or with no readable status; a run started before then and resumed after
    lists only the later sittings, the first from the epoch it resumed at."""
    try:
        sittings = run_status(run_dir).get("sittings", [])
    except (CorruptFileError, OSError):
        return []
    return list(sittings) if isinstance(sittings, list) else []


def sittings_before(sittings: list[dict[str, Any]], epoch: int) -> list[dict[str, Any]]:
    """The sittings that trained some of epochs 1..``epoch``: those that started before it (a
    sitting that started at or after a checkpoint being resumed left nothing that survives)."""
    return [s for s in sittings if isinstance(s, dict) and s.get("from_epoch", 0) < epoch]


def write_status(out: Path, state: str, epoch: int, total_epochs: int,
                 sittings: list[dict[str, Any]] | None = None) -> None:
    """Replace ``status.json``: the run's state, the epoch it reached, the checkpoint format and
    the run's sittings (:func:`new_sitting`; None keeps those the file records)."""
    if sittings is None:
        sittings = run_sittings(out)
    doc = {"state": state, "epoch": epoch, "total_epochs": total_epochs, "format": CHECKPOINT_FORMAT}
    if sittings:
        doc["sittings"] = sittings
    atomic_write_text(out / STATUS_NAME, json.dumps(doc))
