"""Checks every public entry point runs before any work starts.

Canonical data: positions (T, J, 3) or (B, T, J, 3) float32 millimetres and a
boolean mask (T, J) / (B, T, J), True where a joint is observed.
"""

from __future__ import annotations

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError

# Root-relative human poses in mm span hundreds of mm; in metres they stay under ~2.
_METRES_LIMIT = 5.0


def as_numpy(array, name: str = "positions") -> np.ndarray:
    """Convert numpy arrays, torch tensors and nested lists to a float numpy array."""
    if hasattr(array, "detach"):
        array = array.detach().cpu().numpy()
    try:
        out = np.asarray(array)
    except (TypeError, ValueError) as exc:
        raise PosefixInputError(f"{name} must be an array of numbers: {exc}") from None
    if out.dtype == object or not (np.issubdtype(out.dtype, np.number) or out.dtype == bool):
        raise PosefixInputError(f"{name} must hold numbers, got dtype {out.dtype}")
    return out


def check_positions(
    positions,
    skeleton: str | None = None,
    *,
    allow_nan: bool = True,
    min_frames: int = 1,
    name: str = "positions",
) -> np.ndarray:
    """Validate positions and return them as float32; say exactly what is wrong."""
    out = as_numpy(positions, name).astype(np.float32, copy=False)
    if out.ndim not in (3, 4) or out.shape[-1] != 3:
        raise PosefixInputError(
            f"{name} must have shape (frames, joints, 3) or (batch, frames, joints, 3), got {tuple(out.shape)}"
            + ("; reshape (frames, joints*3) data with .reshape(frames, -1, 3)" if out.ndim == 2 else "")
        )
    if skeleton is not None:
        expected = skeletons.get(skeleton).num_joints
        if out.shape[-2] != expected:
            raise PosefixInputError(
                f"{name} has {out.shape[-2]} joints but skeleton {skeleton!r} has {expected}; "
                f"pass the skeleton the data was recorded on, or select its joints first"
            )
    frames = out.shape[-3]
    if frames < min_frames:
        raise PosefixInputError(f"{name} has {frames} frames; at least {min_frames} are needed")
    if np.isinf(out).any():
        raise PosefixInputError(f"{name} contains Inf; mark missing joints with NaN or a mask instead")
    if not allow_nan and np.isnan(out).any():
        raise PosefixInputError(
            f"{name} contains NaN ({int(np.isnan(out).any(-1).sum())} joints) where missing joints are not allowed; "
            "repair the sequence first (e.g. with a Repairer or LinearInterpolation)"
        )
    finite = out[np.isfinite(out)]
    if finite.size and np.abs(finite).max() < _METRES_LIMIT and np.ptp(finite) > 0:
        raise PosefixInputError(
            f"{name} look like metres (largest |coordinate| is {np.abs(finite).max():.3g}); "
            "posefix works in millimetres: multiply by 1000"
        )
    return out


def check_mask(mask, positions: np.ndarray, name: str = "mask") -> np.ndarray:
    """A boolean mask matching ``positions[..., 0]``; NaN under True is an error."""
    if mask is None:
        return ~np.isnan(positions).any(-1)
    out = as_numpy(mask, name)
    if out.shape != positions.shape[:-1]:
        raise PosefixInputError(
            f"{name} must have shape {tuple(positions.shape[:-1])} (one flag per frame and joint), got {tuple(out.shape)}"
        )
    if out.dtype != bool:
        if not np.isin(out, (0, 1)).all():
            raise PosefixInputError(f"{name} must be boolean (True = observed), got values other than 0/1")
        out = out.astype(bool)
    bad = out & np.isnan(positions).any(-1)
    if bad.any():
        raise PosefixInputError(
            f"{name} marks {int(bad.sum())} joints as observed whose positions are NaN; set the mask False there"
        )
    return out


def check_confidence(confidence, mask: np.ndarray, name: str = "confidence") -> np.ndarray | None:
    if confidence is None:
        return None
    out = as_numpy(confidence, name).astype(np.float32)
    if out.shape != mask.shape:
        raise PosefixInputError(f"{name} must have shape {tuple(mask.shape)}, got {tuple(out.shape)}")
    if not np.isfinite(out).all() or out.min() < 0 or out.max() > 1:
        raise PosefixInputError(f"{name} must be finite and within [0, 1]")
    return out


def check_fps(fps, name: str = "fps") -> float:
    try:
        value = float(fps)
    except (TypeError, ValueError):
        raise PosefixInputError(f"{name} must be a number of frames per second, got {fps!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise PosefixInputError(f"{name} must be a positive number of frames per second, got {fps!r}")
    return value
