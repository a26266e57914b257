"""The seeded occlusion and noise patterns of the benchmark protocols.

Every pattern takes clean positions (T, J, 3) in mm and a numpy Generator and
returns the corrupted positions (NaN where missing) and the mask (True =
observed). A missing joint loses all three coordinates.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.validate import check_positions

PATTERNS = (
    "random-joints-0.1", "random-joints-0.2", "random-joints-0.3", "random-joints-0.4",
    "leg-arm", "structured-leg", "missing-frames", "gauss-25", "gauss-50", "estimator",
)
NOISY_PATTERNS = ("gauss-25", "gauss-50", "estimator")
# Not in the protocol: the whole-limb patterns on the other side of the body, to check that a model repairs both sides.
MIRRORED_PATTERNS = ("leg-arm-mirrored", "structured-leg-mirrored")
# The limbs each whole-limb pattern hides (the protocol's hide one side of the body only).
LIMB_OCCLUSIONS = {
    "leg-arm": ("left_arm", "right_leg"), "structured-leg": ("right_leg",),
    "leg-arm-mirrored": ("right_arm", "left_leg"), "structured-leg-mirrored": ("left_leg",),
}


def check_patterns(patterns) -> list[str]:
    """Benchmark corruption names (PATTERNS, or MIRRORED_PATTERNS), or an error that lists them."""
    unknown = [p for p in patterns if p not in PATTERNS + MIRRORED_PATTERNS]
    if unknown:
        raise PosefixInputError(f"unknown corruption {', '.join(unknown)}; available: {', '.join(PATTERNS)} "
                                f"(the protocol's) and {', '.join(MIRRORED_PATTERNS)}")
    return list(patterns)


@dataclass
class Corrupted:
    positions: np.ndarray  # (T, J, 3) float32, NaN where missing, noisy where the pattern adds noise
    mask: np.ndarray  # (T, J) bool, True = observed
    noisy: bool  # whether observed joints carry added noise
    jumps: np.ndarray | None = None  # (T, J) bool: the outlier jumps the pattern made (estimator only)


def _random_joints(shape, p, rng) -> np.ndarray:
    return rng.random(shape) >= p


def _limb_dropout(shape, joints, p, rng) -> np.ndarray:
    mask = np.ones(shape, dtype=bool)
    mask[:, joints] = rng.random((shape[0], len(joints))) >= p
    return mask


def _structured(shape, joints, length, rng) -> np.ndarray:
    mask = np.ones(shape, dtype=bool)
    length = min(length, shape[0])
    start = rng.integers(0, shape[0] - length + 1)
    mask[start:start + length, joints] = False
    return mask


def _missing_frames(shape, fraction, rng) -> np.ndarray:
    mask = np.ones(shape, dtype=bool)
    length = max(1, int(round(fraction * shape[0])))
    start = rng.integers(0, shape[0] - length + 1)
    mask[start:start + length] = False
    return mask


def _correlated_noise(frames, joints, rms_mm, rng, correlation_frames=8.0) -> np.ndarray:
    """AR(1) noise per coordinate whose 3D error length has about ``rms_mm`` RMS."""
    rho = np.exp(-1.0 / correlation_frames)
    white = rng.standard_normal((frames, joints, 3))
    noise = np.empty_like(white)
    noise[0] = white[0]
    for t in range(1, frames):
        noise[t] = rho * noise[t - 1] + np.sqrt(1 - rho**2) * white[t]
    return noise * (rms_mm / np.sqrt(3.0))


def _estimator(clean, skeleton, rng) -> tuple[np.ndarray, np.ndarray]:
    frames, joints, _ = clean.shape
    noisy = clean + _correlated_noise(frames, joints, 50.0, rng)
    jumps = np.zeros((frames, joints), bool)
    # Occasional outliers: a joint jumps 150-400 mm away for 1-3 frames.
    for _ in range(rng.poisson(0.02 * frames)):
        j, t, length = rng.integers(joints), rng.integers(frames), rng.integers(1, 4)
        direction = rng.standard_normal(3)
        noisy[t:t + length, j] += direction / np.linalg.norm(direction) * rng.uniform(150.0, 400.0)
        jumps[t:t + length, j] = True
    mask = _random_joints((frames, joints), 0.1, rng)
    return noisy, mask, jumps


def corrupt(positions, pattern: str, rng: np.random.Generator | int, skeleton: str) -> Corrupted:
    """Apply one named pattern (see ``PATTERNS`` and ``MIRRORED_PATTERNS``) to clean positions (T, J, 3) in mm."""
    clean = check_positions(positions, skeleton, allow_nan=False).astype(np.float64)
    if clean.ndim != 3:
        raise PosefixInputError(f"corrupt takes one sequence (frames, joints, 3), got {clean.shape}")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    skel = skeletons.get(skeleton)
    shape = clean.shape[:2]
    noisy_values, jumps = clean, None
    if (match := re.fullmatch(r"random-joints-(0(?:\.\d+)?|1(?:\.0+)?)", pattern)):
        mask = _random_joints(shape, float(match.group(1)), rng)
    elif pattern in ("leg-arm", "leg-arm-mirrored"):
        mask = _limb_dropout(shape, skel.limbs(LIMB_OCCLUSIONS[pattern]), 0.4, rng)
    elif pattern in ("structured-leg", "structured-leg-mirrored"):
        mask = _structured(shape, skel.limbs(LIMB_OCCLUSIONS[pattern]), 10, rng)
    elif pattern == "missing-frames":
        mask = _missing_frames(shape, 0.2, rng)
    elif (match := re.fullmatch(r"gauss-(\d+(?:\.\d+)?)", pattern)):
        sigma = float(match.group(1))
        noisy_values = clean + rng.normal(0.0, sigma, clean.shape)
        mask = _limb_dropout(shape, skel.limb("left_leg") + skel.limb("right_leg"), 0.5, rng)
    elif pattern == "estimator":
        noisy_values, mask, jumps = _estimator(clean, skel, rng)
    else:
        raise PosefixInputError(f"unknown corruption {pattern!r}; choose one of {', '.join(PATTERNS + MIRRORED_PATTERNS)}")
    out = np.where(mask[..., None], noisy_values, np.nan).astype(np.float32)
    return Corrupted(positions=out, mask=mask, noisy=noisy_values is not clean, jumps=None if jumps is None else jumps & mask)
