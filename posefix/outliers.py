"""Outlier joints: the one-to-three-frame jumps 3D pose estimators make (a joint swapped, a detection lost).

A jump that short is gone from a 7-frame running median of the joint's track, so an observed joint farther than
``threshold_mm`` from that median is flagged, with the distance as its reason; unless the joint moves that fast
anyway: the distance must also be ``SPEED_RATIO`` times the joint's median frame-to-frame step around it (a
swinging foot at 25 fps is 100 mm off its median, at 1-2 steps). The threshold sits above the jitter of an
estimator (tens of mm) and below its jumps (150 mm and more): chosen on Human3.6M's validation subject (S11) with
the benchmark's ``estimator`` corruption.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter

from posefix import skeletons
from posefix.baselines import interpolate_missing

MEDIAN_FRAMES = 7
THRESHOLD_MM = 100.0
SPEED_RATIO = 3.0


@dataclass
class Outliers:
    """``mask`` (..., T, J): True where an observed joint was flagged; ``distance_mm`` (..., T, J) from the track's
    running median (0 where not observed)."""

    mask: np.ndarray
    distance_mm: np.ndarray

    def reasons(self, skeleton: str, fps: float | None = None, limit: int = 10) -> list[str]:
        """One line a flagged run of frames of one joint (a single sequence), at most ``limit``."""
        names = skeletons.get(skeleton).joint_names
        lines = []
        for j in range(self.mask.shape[-1]):
            frames = np.flatnonzero(self.mask[..., j])
            for run in np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1) if len(frames) else []:
                when = f"frame {run[0]}" if len(run) == 1 else f"frames {run[0]}-{run[-1]}"
                if fps:
                    when += f" ({run[0] / fps:.2f} s)"
                lines.append(f"{names[j]} {when}: {self.distance_mm[run, j].max():.0f} mm off its track's "
                             f"{MEDIAN_FRAMES}-frame median")
        return lines[:limit] + ([f"... and {len(lines) - limit} more"] if len(lines) > limit else [])


def find_outliers(positions: np.ndarray, mask: np.ndarray, threshold_mm: float = THRESHOLD_MM) -> Outliers:
    """Flag the observed joints of (..., T, J, 3) positions (mask (..., T, J)) that jump off their track."""
    filled = interpolate_missing(positions, mask)
    size = [1] * filled.ndim
    size[-3] = MEDIAN_FRAMES
    track = median_filter(filled, size=size, mode="nearest")
    distance = np.where(mask, np.linalg.norm(filled - track, axis=-1), 0.0)
    steps = np.linalg.norm(np.diff(filled, axis=-3), axis=-1)
    steps = np.concatenate([steps[..., :1, :], steps], axis=-2)  # (..., T, J): the step into each frame
    speed = median_filter(steps, size=size[:-1], mode="nearest")  # robust to the two steps a jump makes
    flagged = mask & (distance > threshold_mm) & (distance > SPEED_RATIO * speed)
    return Outliers(mask=flagged, distance_mm=distance.astype(np.float32))
