"""Training checkpoints (training/README.md, "Checkpoints"): one file per stage, written
atomically, with a magic string, a format version, the stage's kind and the model config it
was trained with, so that a resume or an export refuses a file that does not fit."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Dict, Optional

import torch
from torch import nn

from .config import Config

CKPT_MAGIC = "meshtalk-edge-checkpoint"
CKPT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is corrupt, of another kind, or does not match the config/data."""


def save_checkpoint(path: Path, payload: Dict) -> None:
    payload = dict(payload, magic=CKPT_MAGIC, version=CKPT_VERSION)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, kind: Optional[str] = None, cfg: Optional[Config] = None) -> Dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint missing")
    try:
        ck = torch.load(path, map_location="cpu")
    except Exception as e:  # pickle/zip errors of every kind
        raise CheckpointError(f"{path}: corrupt or not a checkpoint ({type(e).__name__}: "
                              f"{e})") from e
    if not isinstance(ck, dict) or ck.get("magic") != CKPT_MAGIC:
        raise CheckpointError(f"{path}: not a meshtalk-edge checkpoint")
    if ck.get("version") != CKPT_VERSION:
        raise CheckpointError(f"{path}: checkpoint version {ck.get('version')}, this code "
                              f"reads {CKPT_VERSION}")
    if kind is not None and ck.get("kind") != kind:
        raise CheckpointError(f"{path}: a '{ck.get('kind')}' checkpoint, expected '{kind}'")
    if cfg is not None:
        theirs = ck["config"]["model"]
        ours = cfg.to_dict()["model"]
        diff = [k for k in ours if theirs.get(k) != ours[k]]
        if diff:
            k = diff[0]
            raise CheckpointError(f"{path}: model config differs: {k}={theirs.get(k)!r} in the "
                                  f"checkpoint, {ours[k]!r} requested")
    return ck


def load_state(module: nn.Module, state: Dict, path) -> None:
    try:
        module.load_state_dict(state)
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not fit the model ({str(e)[:300]})") from e
