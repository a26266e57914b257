"""Repair baselines that need no weights: linear interpolation and PCA low-rank completion.

Both are repair stages for ``Pipeline(pre=...)``: a user with no trained model
still gets complete sequences.
"""

from __future__ import annotations

import numpy as np

from posefix.errors import PosefixInputError
from posefix.stages import RepairResult, RepairStage


def interpolate_missing(positions: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Fill missing joints by linear interpolation in time, holding the edges.

    ``positions`` (..., T, J, 3), ``mask`` (..., T, J). A joint never observed
    in a sequence takes the mean of the joints observed in each frame; a
    sequence with nothing observed is an error.
    """
    positions = np.asarray(positions, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    flat = np.nan_to_num(positions.reshape((-1,) + positions.shape[-3:]), nan=0.0)
    seen = mask.reshape((-1,) + mask.shape[-2:])
    if not seen.any(axis=(1, 2)).all():
        raise PosefixInputError("every joint is missing in every frame; there is nothing to repair from")
    frames = flat.shape[1]
    index = np.arange(frames)[None, :, None]
    # Nearest observed frame before and after each frame, per joint.
    before = np.maximum.accumulate(np.where(seen, index, -1), axis=1)
    after = np.flip(np.minimum.accumulate(np.flip(np.where(seen, index, frames), axis=1), axis=1), axis=1)
    never = ~seen.any(axis=1, keepdims=True)
    before = np.where(before < 0, after, before)
    after = np.where(after >= frames, before, after)
    before = np.clip(before, 0, frames - 1)
    after = np.clip(after, 0, frames - 1)
    span = np.maximum(after - before, 1)
    weight = np.where(after > before, (index - before) / span, 0.0)[..., None]
    lo = np.take_along_axis(flat, before[..., None], axis=1)
    hi = np.take_along_axis(flat, after[..., None], axis=1)
    out = (1 - weight) * lo + weight * hi
    if never.any():
        out = _fill_unseen_joints(out, np.broadcast_to(never, seen.shape), seen)
    return out.reshape(positions.shape)


def damped_travel(steps: np.ndarray, decay: float) -> np.ndarray:
    """How many last steps' worth a damped-velocity continuation has moved after ``steps`` frames:
    each frame moves ``decay`` times the previous frame's step (1.0: constant velocity)."""
    steps = np.asarray(steps, dtype=np.float32)
    return steps if decay == 1.0 else (decay * (1 - decay**steps) / (1 - decay)).astype(np.float32)


def extrapolate_future(guess: np.ndarray, future_frames: int, decay: float) -> np.ndarray:
    """Replace the last ``future_frames`` frames of (..., T, J, 3) by a damped-velocity continuation of
    the frame before them: each frame moves by ``decay`` times the previous frame's step."""
    out = np.array(guess, dtype=np.float32, copy=True)
    start = out.shape[-3] - future_frames
    last, previous = out[..., start - 1:start, :, :], out[..., start - 2:start - 1, :, :]
    travelled = damped_travel(np.arange(1, future_frames + 1), decay).reshape(-1, 1, 1)
    out[..., start:, :, :] = last + travelled * (last - previous)
    return out


def extrapolate_edges(guess: np.ndarray, mask: np.ndarray, decay: float) -> np.ndarray:
    """Continue each joint's motion into the gaps at the two ends of (..., T, J, 3) instead of holding
    its first and last observations: a damped-velocity continuation (``damped_travel``) of the step
    between the edge observation and the guess next to it. Interior gaps are left as they are."""
    out = np.array(guess, dtype=np.float32, copy=True)
    shape = out.shape
    flat = out.reshape((-1,) + shape[-3:])
    seen = np.asarray(mask, dtype=bool).reshape(flat.shape[:-1])
    frames = flat.shape[1]
    index = np.arange(frames)[None, :, None]
    last = np.where(seen, index, -1).max(axis=1)  # (N, J); -1: never seen
    first = np.where(seen, index, frames).min(axis=1)
    for edge, neighbour, ahead, valid in (
        (last, last - 1, index - last[:, None], last >= 1),              # trailing gap
        (first, first + 1, first[:, None] - index, first <= frames - 2),  # leading gap
    ):
        at = np.clip(edge, 0, frames - 1)[:, None, :, None]
        nxt = np.clip(neighbour, 0, frames - 1)[:, None, :, None]
        anchor = np.take_along_axis(flat, at, axis=1)
        step = anchor - np.take_along_axis(flat, nxt, axis=1)
        inside = (ahead > 0) & valid[:, None, :]
        continued = anchor + damped_travel(np.maximum(ahead, 0), decay)[..., None] * step
        flat = np.where(inside[..., None], continued, flat)
    return flat.reshape(shape)


def first_guess(observed: np.ndarray, mask: np.ndarray, *, edge_decay: float | None = None, future_frames: int = 0,
                future_decay: float | None = None, hold_edges: np.ndarray | None = None) -> np.ndarray:
    """The Repairer's first guess: linear interpolation of the observed joints; with ``edge_decay``, the
    gaps at the window's ends continue the motion (``extrapolate_edges``) except in the windows marked by
    ``hold_edges`` (one flag per leading index); with ``future_decay``, the last ``future_frames`` frames
    (a forecasting block) continue the frame before them."""
    guess = interpolate_missing(observed, mask).astype(np.float32)
    if edge_decay is not None:
        moving = slice(None) if hold_edges is None else ~np.asarray(hold_edges, dtype=bool)
        guess[moving] = extrapolate_edges(guess[moving], np.asarray(mask, dtype=bool)[moving], edge_decay)
    if future_frames and future_decay is not None:
        guess = extrapolate_future(guess, future_frames, future_decay)
    return guess


def interpolation_span(mask: np.ndarray) -> np.ndarray:
    """For each (frame, joint), the length in frames of the gap that linear interpolation bridges there:
    0 where observed, (next - previous observation) inside a gap, twice the distance to the one
    observation at an edge, and the window length for a joint never observed."""
    seen = np.asarray(mask, dtype=bool)
    frames = seen.shape[-2]
    index = np.arange(frames).reshape((1,) * (seen.ndim - 2) + (frames, 1))
    far = 10 * frames
    before = np.maximum.accumulate(np.where(seen, index, -far), axis=-2)
    after = np.flip(np.minimum.accumulate(np.flip(np.where(seen, index, far), axis=-2), axis=-2), axis=-2)
    has_before, has_after = before > -far, after < far
    span = np.where(has_before & has_after, after - before,
                    np.where(has_before, 2 * (index - before), 2 * (after - index)))
    span = np.where(has_before | has_after, span, frames)
    return np.where(seen, 0, np.minimum(span, frames))


def _fill_unseen_joints(out: np.ndarray, never: np.ndarray, seen: np.ndarray) -> np.ndarray:
    # A joint missing in the whole sequence sits at the mean of the joints seen in each
    # frame (frames with nothing seen hold the nearest frame that has something).
    known = ~never[..., None]
    mean = (out * known).sum(axis=2, keepdims=True) / np.maximum(known.sum(axis=2, keepdims=True), 1)
    return np.where(known, out, mean)


class LinearInterpolation(RepairStage):
    """Missing joints from linear interpolation in time (edges held); observed joints kept."""

    name = "linear-interp"

    def repair_batch(self, positions, mask, confidence=None) -> RepairResult:
        filled = interpolate_missing(positions, mask)
        return RepairResult(positions=filled.astype(np.float32), uncertainty=None)


def low_rank_complete(positions: np.ndarray, mask: np.ndarray, rank: int = 12, iterations: int = 50) -> np.ndarray:
    """Hard-impute: start from linear interpolation, then alternate a rank-``rank``
    PCA of each (frames x coordinates) window with putting the observed values back."""
    filled = interpolate_missing(positions, mask)
    shape = filled.shape
    frames, joints = shape[-3], shape[-2]
    matrix = filled.reshape(-1, frames, joints * 3).astype(np.float64)
    observed = np.repeat(np.asarray(mask, dtype=bool)[..., None], 3, axis=-1).reshape(matrix.shape)
    target = matrix.copy()
    k = min(rank, frames - 1, joints * 3)
    for _ in range(iterations):
        mean = matrix.mean(axis=1, keepdims=True)
        matrix = np.where(observed, target, rank_k_projection(matrix - mean, k) + mean)
    return matrix.reshape(shape)


def rank_k_projection(matrices: np.ndarray, k: int) -> np.ndarray:
    """The best rank-``k`` approximation of each (m, n) matrix, as a truncated SVD gives it, from the eigenvectors
    of the smaller Gram matrix: 1.4-1.9x faster than a batched SVD on 50-frame windows (float64 keeps the
    squared condition number harmless)."""
    if matrices.shape[-2] <= matrices.shape[-1]:
        top = np.linalg.eigh(matrices @ matrices.swapaxes(-1, -2))[1][..., -k:]
        return top @ (top.swapaxes(-1, -2) @ matrices)
    top = np.linalg.eigh(matrices.swapaxes(-1, -2) @ matrices)[1][..., -k:]
    return (matrices @ top) @ top.swapaxes(-1, -2)


class PCACompletion(RepairStage):
    """Missing joints from low-rank (PCA) completion of each window; observed joints kept."""

    name = "pca"

    # Rank 12 had the lowest r-ADE on train-split windows (8, 12, 16, 20 tried).
    def __init__(self, rank: int = 12, iterations: int = 50):
        if rank < 1:
            raise PosefixInputError(f"rank must be at least 1, got {rank}")
        self.rank = rank
        self.iterations = iterations

    def repair_batch(self, positions, mask, confidence=None) -> RepairResult:
        filled = low_rank_complete(positions, mask, self.rank, self.iterations)
        return RepairResult(positions=filled.astype(np.float32), uncertainty=None)


class ZeroFill(RepairStage):
    """No repair: missing joints are set to 0 (the root), what a model that cannot read NaN receives.
    The benchmark's "raw" rows use it to show how a frozen model degrades on occluded input."""

    name = "raw (missing = 0)"

    def repair_batch(self, positions, mask, confidence=None) -> RepairResult:
        return RepairResult(positions=np.where(mask[..., None], np.nan_to_num(positions), 0.0).astype(np.float32))
