"""Read and write the canonical ``.npz`` files (NaN = missing, unknown keys kept)."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from posefix.errors import PosefixInputError
from posefix.io.atomic import atomic_write
from posefix.sequence import Sequence
from posefix.validate import check_fps

_KNOWN = ("positions", "mask", "confidence", "fps", "skeleton")


def load(path: str | os.PathLike, *, skeleton: str | None = None, fps: float | None = None) -> Sequence:
    """Read a posefix ``.npz``. ``skeleton``/``fps`` fill in what the file does not say."""
    path = Path(path)
    if not path.is_file():
        raise PosefixInputError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise PosefixInputError(f"{path}: the file is empty")
    with open(path, "rb") as handle:
        zipped = handle.read(4) == b"PK\x03\x04"
    if not zipfile.is_zipfile(path):
        if zipped:
            raise PosefixInputError(f"{path}: the .npz file is truncated or corrupted (its zip directory is missing)")
        raise PosefixInputError(
            f"{path}: not an .npz file; convert CMU or Human3.6M text with `posefix convert {path} -o out.npz`"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise PosefixInputError(f"{path}: holds object arrays (pickled Python objects), which posefix never loads "
                                    "(a pickle can run code); save plain numeric arrays") from None
        raise PosefixInputError(f"{path}: the .npz file is truncated or corrupted ({exc})") from None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise PosefixInputError(f"{path}: the .npz file is truncated or corrupted ({exc})") from None
    if "positions" not in arrays:
        raise PosefixInputError(f"{path}: no 'positions' array (found: {', '.join(arrays) or 'nothing'})")
    file_skeleton = _scalar_text(arrays, "skeleton", path)
    file_fps = _file_fps(arrays, path)
    if skeleton is not None and file_skeleton is not None and skeleton != file_skeleton:
        raise PosefixInputError(f"{path}: the file says skeleton {file_skeleton!r}, but {skeleton!r} was asked for "
                                "(leave --skeleton out to use the file's)")
    if fps is not None and file_fps is not None and abs(check_fps(fps) - file_fps) > 1e-9:
        raise PosefixInputError(f"{path}: the file says {file_fps:g} fps, but {fps:g} was asked for "
                                "(leave --fps out to use the file's; resample with `posefix convert` to change it)")
    chosen_skeleton = file_skeleton if file_skeleton is not None else skeleton
    chosen_fps = file_fps if file_fps is not None else fps
    if chosen_skeleton is None or chosen_fps is None:
        missing = [n for n, v in (("skeleton", chosen_skeleton), ("fps", chosen_fps)) if v is None]
        flags = " and ".join(f"--{n}" for n in missing)
        raise PosefixInputError(f"{path}: the file does not say its {' and '.join(missing)}; pass {flags} "
                                f"(or {', '.join(f'{n}=...' for n in missing)} to posefix.load)")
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


def _scalar_text(arrays: dict, key: str, path: Path) -> str | None:
    if key not in arrays:
        return None
    value = arrays[key]
    if value.ndim != 0 or value.dtype.kind not in "US":
        raise PosefixInputError(f"{path}: '{key}' must be one name (a string), got an array of shape {value.shape} "
                                f"and dtype {value.dtype}")
    return str(value)


def _file_fps(arrays: dict, path: Path) -> float | None:
    if "fps" not in arrays:
        return None
    value = arrays["fps"]
    if value.ndim != 0 or value.dtype.kind not in "iuf":
        raise PosefixInputError(f"{path}: 'fps' must be one number, got {value!r}; rewrite it as a number")
    try:
        return check_fps(value.item())
    except PosefixInputError as exc:
        raise PosefixInputError(f"{path}: the file's {exc}") from None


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
