"""Error metrics in millimetres (numpy in, floats or arrays out)."""

from __future__ import annotations

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError

# Protocol P1 horizons: 80 ... 1000 ms at 25 fps, as 1-based future frame numbers.
HORIZON_MS = (80, 160, 320, 400, 560, 720, 880, 1000)


def horizon_frames(fps: float = 25.0, horizons_ms=HORIZON_MS) -> list[int]:
    return [int(round(ms * fps / 1000.0)) for ms in horizons_ms]


def _same_shape(pred, target):
    pred, target = np.asarray(pred, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise PosefixInputError(f"prediction shape {pred.shape} does not match target shape {target.shape}")
    return pred, target


def joint_errors(pred, target) -> np.ndarray:
    """L2 distance per joint, shape (..., T, J)."""
    pred, target = _same_shape(pred, target)
    return np.linalg.norm(pred - target, axis=-1)


def acceleration_error(pred, target, where=None) -> float:
    """Mean L2 difference of the second differences (mm per frame squared) over frames 1..T-2 and joints,
    as SmoothNet reports it; ``where`` (..., T, J) limits it to joints seen in all three frames."""
    pred, target = _same_shape(pred, target)
    difference = np.linalg.norm(np.diff(pred, 2, axis=-3) - np.diff(target, 2, axis=-3), axis=-1)
    if where is None:
        return float(difference.mean())
    where = np.asarray(where, dtype=bool)
    valid = where[..., 2:, :] & where[..., 1:-1, :] & where[..., :-2, :]
    return float(np.nan_to_num(difference)[valid].mean()) if valid.any() else float("nan")


def r_ade(pred, target, missing) -> float:
    """Mean L2 error over the joints that were missing in the input."""
    errors = joint_errors(pred, target)
    missing = np.asarray(missing, dtype=bool)
    if not missing.any():
        return float("nan")
    return float(errors[missing].mean())


def masked_error(pred, target, where) -> float:
    """Mean L2 error over the joints selected by ``where`` (e.g. observed-but-noisy ones)."""
    return r_ade(pred, target, where)


def mpjpe_per_frame(pred, target) -> np.ndarray:
    """Mean per-joint position error for each future frame, averaged over the batch: (T,)."""
    errors = joint_errors(pred, target)
    return errors.mean(axis=-1).reshape(-1, errors.shape[-2]).mean(axis=0)


def mpjpe_at(pred, target, fps: float = 25.0, horizons_ms=HORIZON_MS) -> dict[int, float]:
    """MPJPE at each horizon in ms (frame ``round(ms * fps / 1000)``, 1-based)."""
    per_frame = mpjpe_per_frame(pred, target)
    out = {}
    for ms, frame in zip(horizons_ms, horizon_frames(fps, horizons_ms)):
        if frame > len(per_frame):
            raise PosefixInputError(f"horizon {ms} ms needs {frame} future frames, the forecast has {len(per_frame)}")
        out[ms] = float(per_frame[frame - 1])
    return out


def ade(pred, target) -> float:
    """Mean error over all future frames."""
    return float(mpjpe_per_frame(pred, target).mean())


def fde(pred, target) -> float:
    """Error at the last future frame."""
    return float(mpjpe_per_frame(pred, target)[-1])


def literature_mpjpe_per_frame(pred_subset, target_full, subset: str) -> np.ndarray:
    """The literature's MPJPE: paste the subset into a copy of the full ground truth,
    copy the duplicated joints (ignore <- equal) and average over all joints.

    ``pred_subset`` (..., T, Js, 3) on skeleton ``subset``; ``target_full`` (..., T, Jfull, 3).
    Units follow the inputs (the literature reports CMU in code units).
    """
    skel = skeletons.get(subset)
    target_full = np.asarray(target_full, dtype=np.float64)
    full = target_full.copy()
    full[..., list(skel.full_indices), :] = pred_subset
    ignore, equal = skeletons.evaluation_lists(skel.full)
    full[..., ignore, :] = full[..., equal, :]
    return mpjpe_per_frame(full, target_full)
