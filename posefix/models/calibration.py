"""A calibrated uncertainty: the radius within which a repaired joint's true position lies with a stated probability.

The spread of a Repairer's samples ranks its errors but is far too small (its samples hardly differ). How
much too small depends on how hard the gap is: its span (posefix.baselines.interpolation_span) and how
noisy the sequence's observations are (``noise_level``). So the radius is a base size times a factor looked
up by those two, each factor the ``coverage`` quantile of error / base over the repaired joints of that bin,
fitted on motion the model never trained on (posefix.train.calibration). The base is the spread plus 1 mm,
or, fitted with it, a power of that times a power of how fast the repaired joint moves (fast joints are
repaired worse) times a scale per joint (hands and feet worse than hips), and optionally powers of the span
and noise level themselves: the bins are coarse, and within one the error still grows with both. Where the
calibration says so, the span a joint is looked up by grows with the share of its frame's joints that are
missing too: a joint missing with the whole frame has no neighbour to be repaired from.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

SPREAD_FLOOR_MM = 1.0
SPEED_UNIT_MM_S = 100.0  # the speed term of the base is (1 + speed / this) ** speed_exponent


def joint_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """(B, T, J, 3) mm -> (B, T, J) mm/s: how fast each joint moves (central differences, one-sided at the ends)."""
    if positions.shape[1] < 2:
        return np.zeros(positions.shape[:-1], np.float32)
    return (np.linalg.norm(np.gradient(positions, axis=1), axis=-1) * fps).astype(np.float32)


def noise_level(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(B, T, J, 3), (B, T, J) -> (B,) the median size (mm) of the second difference of the joints observed in three
    frames in a row: a few mm for clean motion, far more for noisy observations; 0 where there is none."""
    values = np.nan_to_num(np.asarray(values, np.float32))
    out = np.zeros(len(values), np.float32)
    if values.shape[1] < 3:
        return out
    second = np.linalg.norm(values[:, 2:] - 2 * values[:, 1:-1] + values[:, :-2], axis=-1)
    seen = mask[:, 2:] & mask[:, 1:-1] & mask[:, :-2]
    for b in range(len(values)):
        if seen[b].any():
            out[b] = np.median(second[b][seen[b]])
    return out


class UncertaintyCalibration(BaseModel):
    model_config = ConfigDict(extra="forbid")

    coverage: float = Field(0.9, gt=0, lt=1, description="the probability the radius is fitted for")
    span_edges: list[int] = Field(description="lower edges (frames) of the gap-span bins, the first 1")
    noise_edges: list[float] = Field(description="lower edges (mm) of the noise-level bins, the first 0")
    factors: list[list[float]] = Field(description="[noise bin][span bin] multiple of (spread + 1 mm)")
    fitted_on: str = ""
    held_out_coverage: dict[str, float] = Field({}, description="fraction of repaired joints within the radius, by "
                                                "pattern, on the windows it was fitted on")
    rank_correlation: float | None = Field(None, description="Spearman correlation of radius and error there")
    spread_exponent: float = Field(1.0, description="the base is (spread + 1 mm) to this power ...")
    speed_exponent: float = Field(0.0, description="... times (1 + speed / 100 mm/s) to this power ...")
    span_exponent: float = Field(0.0, description="... times (1 + gap span in frames) to this power ...")
    noise_exponent: float = Field(0.0, description="... times (1 + noise level in mm) to this power ...")
    joint_scales: list[float] | None = Field(None, description="... times this scale per joint (None: 1)")
    frame_share_weight: float = Field(0.0, ge=0, description="span and base take the gap span times (1 + this x the "
                                      "share of the frame's joints missing)")

    @model_validator(mode="after")
    def _shapes(self) -> UncertaintyCalibration:
        if len(self.factors) != len(self.noise_edges) or any(len(row) != len(self.span_edges) for row in self.factors):
            raise ValueError("factors must have one row per noise bin and one column per span bin")
        return self

    def effective_span(self, span: np.ndarray, missing_share: np.ndarray | None) -> np.ndarray:
        """The gap span (frames), lengthened where the frame's other joints are missing too (``frame_share_weight``)."""
        if not self.frame_share_weight or missing_share is None:
            return np.asarray(span)
        return np.asarray(span, np.float64) * (1.0 + self.frame_share_weight * np.asarray(missing_share, np.float64))

    def base(self, spread: np.ndarray, speed: np.ndarray | None = None, joint: np.ndarray | None = None,
             span: np.ndarray | None = None, level: np.ndarray | None = None) -> np.ndarray:
        """The size the factors multiply: from the samples' spread (mm), the joint's speed (mm/s), its index, and
        where the calibration has those terms, the (effective) gap span (frames) and noise level (mm)."""
        size = (np.asarray(spread, np.float64) + SPREAD_FLOOR_MM) ** self.spread_exponent
        if self.speed_exponent and speed is not None:
            size = size * (1.0 + np.asarray(speed, np.float64) / SPEED_UNIT_MM_S) ** self.speed_exponent
        if self.span_exponent and span is not None:
            size = size * (1.0 + np.asarray(span, np.float64)) ** self.span_exponent
        if self.noise_exponent and level is not None:
            size = size * (1.0 + np.asarray(level, np.float64)) ** self.noise_exponent
        if self.joint_scales is not None and joint is not None:
            size = size * np.asarray(self.joint_scales, np.float64)[joint]
        return size

    def radius(self, spread: np.ndarray, span: np.ndarray, level: np.ndarray, speed: np.ndarray | None = None,
               joint: np.ndarray | None = None, missing_share: np.ndarray | None = None) -> np.ndarray:
        """Radius (mm) from the samples' spread (mm), the gap span (frames), the sequence's noise level (mm), and,
        where the calibration uses them, the joint's speed (mm/s), its index and the share of its frame's joints
        missing; all of one shape (``joint`` may be the joints' indices alone, broadcast along the last axis)."""
        span = self.effective_span(span, missing_share)
        column = np.clip(np.searchsorted(self.span_edges, span, side="right") - 1, 0, len(self.span_edges) - 1)
        row = np.clip(np.searchsorted(self.noise_edges, level, side="right") - 1, 0, len(self.noise_edges) - 1)
        return (np.asarray(self.factors, np.float64)[row, column] * self.base(spread, speed, joint, span, level)).astype(np.float32)
