"""Readers for the CMU-Mocap (117 columns, 120 Hz) and Human3.6M (99 columns, 50 Hz) exp-map text files."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.io.fk import protocol_fk
from posefix.io.resample import resample
from posefix.validate import check_fps
from posefix.sequence import Sequence

FORMATS = {"cmu": ("cmu38", 117), "h36m": ("h36m32", 99)}
DEFAULT_SKELETON = {"cmu": "cmu25", "h36m": "h36m22"}


def read_rows(path: str | os.PathLike) -> np.ndarray:
    """The comma-separated float rows of a text file, checked for a consistent width."""
    path = Path(path)
    if not path.is_file():
        raise PosefixInputError(f"{path}: no such file")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise PosefixInputError(f"{path}: not a text file of comma-separated numbers") from None
    if not text.strip():
        raise PosefixInputError(f"{path}: the file is empty")
    try:
        rows = np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2)
    except ValueError:
        _explain_bad_rows(path, text)
        raise
    if rows.size == 0:
        raise PosefixInputError(f"{path}: the file is empty")
    if not np.isfinite(rows).all():
        raise PosefixInputError(f"{path}: contains NaN or Inf values")
    return rows


def _explain_bad_rows(path: Path, text: str) -> None:
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines:
        raise PosefixInputError(f"{path}: the file is empty")
    width = len(lines[0].split(","))
    for number, line in enumerate(lines, start=1):
        values = line.split(",")
        if len(values) != width:
            raise PosefixInputError(
                f"{path}: line {number} has {len(values)} values, line 1 has {width}; the file is truncated or mixed"
            )
        try:
            [float(v) for v in values]
        except ValueError:
            raise PosefixInputError(f"{path}: line {number} holds something that is not a number") from None


def detect_format(rows: np.ndarray, path: str | os.PathLike = "input") -> str:
    for name, (_, width) in FORMATS.items():
        if rows.shape[1] == width:
            return name
    raise PosefixInputError(
        f"{path}: {rows.shape[1]} values a line; CMU exp-map files have 117 and Human3.6M files 99"
    )


def read_expmap(
    path: str | os.PathLike,
    *,
    fps: float = 25.0,
    skeleton: str | None = None,
    format: str | None = None,
    phase: float = 0.0,
) -> Sequence:
    """Read an exp-map text file into canonical positions (mm, root-relative) at ``fps`` on ``skeleton``.

    ``format`` is "cmu" or "h36m"; by default it is recognised from the number of columns.
    ``phase`` shifts the resampling grid by a fraction of an output frame (used for augmentation).
    """
    rows = read_rows(path)
    found = detect_format(rows, path)
    if format is not None and format != found:
        raise PosefixInputError(f"{path}: --format {format} was given but the file has the {found} layout ({rows.shape[1]} columns)")
    full_name, _ = FORMATS[found]
    skeleton = skeleton or DEFAULT_SKELETON[found]
    target = skeletons.get(skeleton)
    if target.full != full_name:
        raise PosefixInputError(f"{path}: skeleton {skeleton!r} is not a subset of {full_name}, the skeleton of {found} files")
    if found == "cmu":
        rows = rows[1:]  # row 0 of every CMU file is the same rest row, not motion
    else:
        rows = rows.copy()
        rows[:, :6] = 0.0  # the protocol drops the per-frame root displacement and rotation
    if len(rows) < 2:
        raise PosefixInputError(f"{path}: only {len(rows)} frame(s) of motion; at least 2 are needed")
    full = skeletons.get(full_name)
    expmaps = rows[:, np.asarray(full.expmap_columns)]
    positions = protocol_fk(expmaps, full)[:, list(target.full_indices)]
    native = skeletons.native_fps(full_name)
    positions, _ = resample(positions, native, check_fps(fps), phase=phase)
    if len(positions) < 2:
        raise PosefixInputError(f"{path}: {len(rows) / native:.2f} s of motion at {fps:g} fps is {len(positions)} frame; "
                                "at least 2 are needed: choose a higher --fps")
    return Sequence(positions=positions.astype(np.float32), fps=fps, skeleton=skeleton)
