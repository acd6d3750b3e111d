"""The checkpoint codec: a training state as checksummed bytes, and back.

Checkpoints are written in format 2: the pickled training state (``torch.save``, loaded back with
``weights_only=True``) wrapped together with its SHA-256, so damaged bytes are detected instead of
resumed from. The state carries the run's config hash and a copy of ``progress.csv`` up to the
checkpoint's epoch. :func:`arrays_to_tensors` / :func:`tensors_to_arrays` carry the numpy parts of
a state through ``weights_only`` loading.

Format 1 (folders written before format 2: a bare state dict, no checksum, no copy of the log)
still reads; the first resume verifies it against the log and rewrites the checkpoint in format 2
(:func:`upgrade_legacy_checkpoint`).

torch is imported by the functions that need it, so that reading a run folder's documents and
log (the metrics, the reports) does not load it.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from safecl.runfolder.errors import CorruptFileError
from safecl.runfolder.files import CHECKPOINT_DIR, atomic_write_bytes

CHECKPOINT_FORMAT = 2


def arrays_to_tensors(obj: Any) -> Any:
    """numpy arrays and scalars -> tensors and Python numbers, so ``weights_only`` loads it.

    An array becomes ``{"__ndarray__": tensor}`` (a copy, contiguous), so that
    :func:`tensors_to_arrays` gives back numpy arrays of the same dtype and values; dicts, lists
    and tuples are converted throughout (tuples become lists).
    """
    if isinstance(obj, np.ndarray):
        import torch

        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: arrays_to_tensors(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [arrays_to_tensors(v) for v in obj]
    return obj


def tensors_to_arrays(obj: Any) -> Any:
    """The inverse of :func:`arrays_to_tensors`: wrapped tensors back to numpy arrays."""
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return obj["__ndarray__"].numpy()
        return {k: tensors_to_arrays(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [tensors_to_arrays(v) for v in obj]
    return obj


def kept_checkpoint_path(run_dir: str | Path, epoch: int) -> Path:
    """Where a run keeps the checkpoint of ``epoch`` past later ones
    (:attr:`~safecl.config.TrainConfig.keep_checkpoint`): ``checkpoints/epoch<k>.pt``."""
    return Path(run_dir) / CHECKPOINT_DIR / f"epoch{epoch:04d}.pt"


def encode_checkpoint(state: dict) -> bytes:
    """Format 2: ``{"format", "sha256", "epoch", "config_hash", "payload"}``, payload the state."""
    import torch

    inner = io.BytesIO()
    torch.save(state, inner)
    payload = inner.getvalue()
    outer = {"format": CHECKPOINT_FORMAT, "sha256": hashlib.sha256(payload).hexdigest(),
             "epoch": int(state["epoch"]), "config_hash": state["config_hash"],
             "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}
    buf = io.BytesIO()
    torch.save(outer, buf)
    return buf.getvalue()


@dataclass
class Checkpoint:
    state: dict
    format: int
    path: Path

    @property
    def epoch(self) -> int:
        return int(self.state["epoch"])

    @property
    def log_text(self) -> str | None:
        return self.state.get("progress_csv")


def read_checkpoint(path: Path) -> Checkpoint:
    """Load and verify a checkpoint (format 2 checksum; format 1 as it is); never runs code."""
    import torch

    damaged = "restore it from a backup or start again with --overwrite"
    try:
        outer = torch.load(path, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a damaged zip/pickle
        raise CorruptFileError(path, f"cannot be read as a checkpoint ({type(exc).__name__})",
                               damaged) from None
    if not isinstance(outer, dict):
        raise CorruptFileError(path, "is not a safecl checkpoint", damaged)
    if outer.get("format") == CHECKPOINT_FORMAT:
        payload = outer["payload"].numpy().tobytes() if isinstance(outer.get("payload"), torch.Tensor) else b""
        if hashlib.sha256(payload).hexdigest() != outer.get("sha256"):
            raise CorruptFileError(path, "fails its checksum: the file was damaged", damaged)
        try:
            state = torch.load(io.BytesIO(payload), weights_only=True)
        except Exception as exc:  # noqa: BLE001
            raise CorruptFileError(path, f"holds an unreadable state ({type(exc).__name__})",
                                   damaged) from None
        fmt = CHECKPOINT_FORMAT
    else:
        state, fmt = outer, 1
    if not isinstance(state, dict) or not isinstance(state.get("epoch"), int) or "agent" not in state:
        raise CorruptFileError(path, "is not a safecl checkpoint", damaged)
    return Checkpoint(state, fmt, path)


def upgrade_legacy_checkpoint(ckpt: Checkpoint, log_lines: list[str]) -> Checkpoint:
    """Rewrite a format-1 checkpoint as format 2, with a copy of the verified log."""
    state = {**ckpt.state, "progress_csv": "".join(log_lines[: ckpt.epoch + 1])}
    atomic_write_bytes(ckpt.path, encode_checkpoint(state))
    return Checkpoint(state, CHECKPOINT_FORMAT, ckpt.path)
