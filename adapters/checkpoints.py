"""Load a third-party ``ckpt_best.pth.tar`` into the user's model, only when the caller trusts it."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from posefix.errors import PosefixWeightsError


def load_official_checkpoint(model: torch.nn.Module, path: str | os.PathLike, *, trust_pickle: bool = False,
                             strict: bool = True) -> dict:
    """Load the ``state_dict`` of an official HRI/PGBIG checkpoint into ``model``; returns the other entries.

    These files are pickled dicts ``{'epoch', 'lr', 'err', 'state_dict', 'optimizer'}`` whose
    ``err`` is a numpy scalar, so they cannot be read without unpickling, and unpickling can run
    arbitrary code. Pass ``trust_pickle=True`` only for files from a source you trust.
    """
    path = Path(path)
    if not path.is_file():
        raise PosefixWeightsError(f"{path}: no such checkpoint file")
    if not trust_pickle:
        try:
            checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # noqa: BLE001 - any refusal means the file needs unpickling
            raise PosefixWeightsError(
                f"{path}: this checkpoint can only be read by unpickling it, and a pickle can run code. "
                "If you trust where it came from, call load_official_checkpoint(..., trust_pickle=True)"
            ) from None
    else:
        checkpoint = torch.load(path, map_location="cpu", weights_only=False)
    state = checkpoint.get("state_dict", checkpoint) if isinstance(checkpoint, dict) else None
    if not isinstance(state, dict):
        raise PosefixWeightsError(f"{path}: expected a dict with a 'state_dict', got {type(checkpoint).__name__}")
    state = {k.removeprefix("module."): v for k, v in state.items()}
    try:
        model.load_state_dict(state, strict=strict)
    except RuntimeError as exc:
        raise PosefixWeightsError(f"{path}: the checkpoint does not fit the model:\n{exc}") from None
    return {k: v for k, v in checkpoint.items() if k != "state_dict"} if isinstance(checkpoint, dict) else {}
