"""Change the frame rate of a sequence by linear interpolation in time."""

from __future__ import annotations

import numpy as np

from posefix.errors import PosefixInputError


def resample_times(num_frames: int, src_fps: float, dst_fps: float, phase: float = 0.0) -> np.ndarray:
    """Positions (in source frames) of the output frames; ``phase`` in output frames, in [0, 1)."""
    if src_fps <= 0 or dst_fps <= 0:
        raise PosefixInputError(f"frame rates must be positive, got {src_fps} -> {dst_fps}")
    duration = (num_frames - 1) / src_fps
    times = np.arange(phase / dst_fps, duration + 1e-9, 1.0 / dst_fps)
    return times * src_fps


def resample(
    positions: np.ndarray,
    src_fps: float,
    dst_fps: float,
    mask: np.ndarray | None = None,
    phase: float = 0.0,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Resample (T, ...) positions from ``src_fps`` to ``dst_fps``.

    With a mask (T, J), an output joint counts as observed only when both
    source frames it is interpolated from observe it.
    """
    if src_fps == dst_fps and phase == 0.0:
        return positions.copy(), None if mask is None else mask.copy()
    where = resample_times(len(positions), src_fps, dst_fps, phase)
    lower = np.floor(where).astype(int)
    upper = np.minimum(lower + 1, len(positions) - 1)
    weight = (where - lower).reshape((-1,) + (1,) * (positions.ndim - 1))
    # Missing entries may hold NaN; zero them so they cannot leak into kept frames.
    filled = np.nan_to_num(positions, nan=0.0) if mask is not None else positions
    out = (1 - weight) * filled[lower] + weight * filled[upper]
    new_mask = None
    if mask is not None:
        exact = (where - lower) < 1e-9
        new_mask = mask[lower] & (mask[upper] | exact[:, None])
        out[~new_mask] = np.nan
    return out.astype(positions.dtype), new_mask
