"""Read and write the canonical ``.npz`` files (NaN = missing, unknown keys kept)."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from posefix.errors import PosefixInputError
from posefix.io.atomic import atomic_write
from posefix.sequence import Sequence

_KNOWN = ("positions", "mask", "confidence", "fps", "skeleton")


def load(path: str | os.PathLike, *, skeleton: str | None = None, fps: float | None = None) -> Sequence:
    """Read a posefix ``.npz``. ``skeleton``/``fps`` fill in what the file does not say."""
    path = Path(path)
    if not path.is_file():
        raise PosefixInputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise PosefixInputError(f"{path}: the file is empty")
    if not zipfile.is_zipfile(path):
        raise PosefixInputError(
            f"{path}: not an .npz file; convert CMU or Human3.6M text with `posefix convert {path} -o out.npz`"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise PosefixInputError(f"{path}: the .npz file is truncated or corrupted ({exc})") from None
    if "positions" not in arrays:
        raise PosefixInputError(f"{path}: no 'positions' array (found: {', '.join(arrays) or 'nothing'})")
    file_skeleton = str(arrays["skeleton"]) if "skeleton" in arrays else None
    file_fps = float(arrays["fps"]) if "fps" in arrays else None
    if skeleton is not None and file_skeleton is not None and skeleton != file_skeleton:
        raise PosefixInputError(f"{path}: the file says skeleton {file_skeleton!r}, but {skeleton!r} was asked for")
    chosen_skeleton = file_skeleton or skeleton
    chosen_fps = file_fps or fps
    if chosen_skeleton is None or chosen_fps is None:
        missing = [n for n, v in (("skeleton", chosen_skeleton), ("fps", chosen_fps)) if v is None]
        raise PosefixInputError(f"{path}: the file does not say its {' and '.join(missing)}; pass them explicitly")
    try:
        return Sequence(
            positions=arrays["positions"],
            mask=arrays.get("mask"),
            confidence=arrays.get("confidence"),
            fps=chosen_fps,
            skeleton=chosen_skeleton,
            extras={k: v for k, v in arrays.items() if k not in _KNOWN},
        )
    except PosefixInputError as exc:
        raise PosefixInputError(f"{path}: {exc}") from None


def atomic_savez(path: str | os.PathLike, arrays: dict[str, np.ndarray], *, source: str | os.PathLike | None = None) -> Path:
    """Write arrays to ``path`` through a temporary file, so a crash leaves no half file."""
    path = Path(path)
    if path.suffix != ".npz":
        raise PosefixInputError(f"{path}: output files must end in .npz")
    if source is not None and path.resolve() == Path(source).resolve():
        raise PosefixInputError(f"{path}: the output path is the input file; choose another output so the input is kept")

    def write(tmp: str) -> None:
        with open(tmp, "wb") as handle:
            np.savez(handle, **arrays)

    return atomic_write(path, write)


def save(path: str | os.PathLike, sequence: Sequence, *, source: str | os.PathLike | None = None, **arrays) -> Path:
    """Write a sequence (and any extra arrays) atomically; ``source`` guards against overwriting the input."""
    payload = dict(sequence.extras)
    payload.update(
        positions=sequence.positions.astype(np.float32),
        mask=sequence.mask,
        fps=np.float64(sequence.fps),
        skeleton=np.str_(sequence.skeleton),
    )
    if sequence.confidence is not None:
        payload["confidence"] = sequence.confidence
    payload.update({k: np.asarray(v) for k, v in arrays.items()})
    return atomic_savez(path, payload, source=source)
