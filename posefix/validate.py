"""Checks every public entry point runs before any work starts.

Canonical data: positions (T, J, 3) or (B, T, J, 3) float32 millimetres and a
boolean mask (T, J) / (B, T, J), True where a joint is observed.
"""

from __future__ import annotations

import warnings

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError, PosefixModelError

# Root-relative human poses in mm span hundreds of mm; in metres they stay under ~2.
_METRES_LIMIT = 5.0
# In centimetres a body spans about 200 units; in mm about 2000 (a frame of a walking subject, root-relative).
_CENTIMETRES_SPAN = 300.0
# No pose in mm, even in a mocap room's coordinates, is a kilometre from the origin.
_ABSURD_MM = 1e6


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


def as_real(array, name: str) -> np.ndarray:
    """A float numpy array of real numbers: booleans and complex numbers are refused, not cast."""
    out = as_numpy(array, name)
    if out.dtype == bool or np.issubdtype(out.dtype, np.complexfloating):
        raise PosefixInputError(f"{name} must hold real coordinates in mm, got dtype {out.dtype}")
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
    # A copy: no stage may change the caller's array.
    out = np.array(as_real(positions, name), dtype=np.float32, copy=True)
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
    if out.ndim == 4 and out.shape[0] == 0:
        raise PosefixInputError(f"{name} is a batch of zero sequences; pass at least one")
    if out.shape[-2] == 0:
        raise PosefixInputError(f"{name} has zero joints")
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
    largest = float(np.abs(finite).max()) if finite.size else 0.0
    if finite.size and largest < _METRES_LIMIT and np.ptp(finite) > 0:
        raise PosefixInputError(
            f"{name} look like metres (largest |coordinate| is {largest:.3g}); "
            "posefix works in millimetres: multiply by 1000"
        )
    if largest > _ABSURD_MM:
        raise PosefixInputError(
            f"{name} reach {largest:.3g} mm from the origin, far beyond any body; "
            "check the units and mark missing joints with NaN, not a huge value"
        )
    span = _largest_pose_span(out)
    if 0 < span < _CENTIMETRES_SPAN and out.shape[-2] >= 10:
        raise PosefixInputError(
            f"{name} look like centimetres (the widest pose spans {span:.3g} units; a body in mm spans over a "
            "thousand): multiply by 10"
        )
    return out


def _largest_pose_span(positions: np.ndarray) -> float:
    """The largest extent (max - min over joints, largest axis) of any frame's pose, ignoring NaN."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        span = np.nanmax(positions, axis=-2) - np.nanmin(positions, axis=-2)
    span = span[np.isfinite(span)]
    return float(span.max()) if span.size else 0.0


def check_mask(mask, positions: np.ndarray, name: str = "mask") -> np.ndarray:
    """A boolean mask matching ``positions[..., 0]``; NaN under True is an error."""
    if mask is None:
        return ~np.isnan(positions).any(-1)
    out = np.array(as_numpy(mask, name), copy=True)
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
    out = np.array(as_real(confidence, name), dtype=np.float32, copy=True)
    if out.shape != mask.shape:
        raise PosefixInputError(f"{name} must have shape {tuple(mask.shape)}, got {tuple(out.shape)}")
    if not np.isfinite(out).all() or out.min() < 0 or out.max() > 1:
        raise PosefixInputError(f"{name} must be finite and within [0, 1]")
    return out


# Rates outside this range are not motion capture or video (and would make resampling allocate absurdly).
MIN_FPS, MAX_FPS = 0.1, 10_000.0


def check_fps(fps, name: str = "fps") -> float:
    """A frame rate as a float; booleans, strings, arrays, NaN, Inf and absurd rates are refused."""
    if isinstance(fps, np.ndarray) and fps.ndim == 0:
        fps = fps.item()
    if isinstance(fps, (bool, np.bool_)) or not isinstance(fps, (int, float, np.integer, np.floating)):
        raise PosefixInputError(f"{name} must be a number of frames per second, got {fps!r}")
    value = float(fps)
    if not np.isfinite(value) or value <= 0:
        raise PosefixInputError(f"{name} must be a positive number of frames per second, got {fps!r}")
    if not MIN_FPS <= value <= MAX_FPS:
        raise PosefixInputError(f"{name} must be between {MIN_FPS:g} and {MAX_FPS:g} frames per second, got {fps!r}")
    return value


def check_count(value, name: str, minimum: int = 1) -> int:
    """A whole number of at least ``minimum`` (frames, steps, samples); 2.7 or True is refused, not truncated."""
    if isinstance(value, (bool, np.bool_)):
        raise PosefixInputError(f"{name} must be a whole number, got {value!r}")
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        value = int(value)
    if not isinstance(value, (int, np.integer)):
        raise PosefixInputError(f"{name} must be a whole number, got {value!r}")
    if value < minimum:
        raise PosefixInputError(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def check_seed(seed) -> int | None:
    """None or a seed torch and numpy accept (0 to 2**63 - 1)."""
    if seed is None:
        return None
    value = check_count(seed, "seed", minimum=0)
    if value >= 2**63:
        raise PosefixInputError(f"seed must be below 2**63, got {value}")
    return value


def check_output(array, stage: str, shape: tuple | None = None) -> None:
    """A stage's result must be finite and of the expected shape; otherwise the model, not the input, is at fault."""
    values = np.asarray(array)
    if shape is not None and values.shape != tuple(shape):
        raise PosefixModelError(f"{stage} returned shape {values.shape}, expected {tuple(shape)}")
    if not np.isfinite(values).all():
        bad = int((~np.isfinite(values)).any(-1).sum()) if values.ndim else 1
        raise PosefixModelError(
            f"{stage} returned NaN or Inf for {bad} joints from valid input: its weights or configuration are "
            "broken (NaN weights, a zero scale); reload or retrain the model"
        )
