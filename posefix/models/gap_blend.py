"""The gap blend: how much of the network's repair to keep over linear interpolation, by limb and gap.

Over long gaps of limbs whose motion the rest of the body says little about (both arms hidden for a second),
the network's repair is no better than linear interpolation between the gap's ends, and the average of the two
beats either. The blend keeps a fitted share of the network's departure from the interpolation for each joint,
each gap position (inside the sequence, or at an end, where interpolation holds the one observation and the
network continues the motion) and each span of the gap (the frames interpolation bridges, in seconds:
posefix.baselines.interpolation_span), fitted on motion the model was not tuned on (posefix.train.gap_blend).
Observed joints are not touched.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from posefix.baselines import interpolate_missing, interpolation_span


class GapBlendConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    span_seconds: list[float] = Field(description="upper edges (s) of the span bins, increasing; longer spans fall in "
                                      "the last bin")
    shares: list[list[list[float]]] = Field(
        description="(J, 2, span bins) share in [0, 1] of the network's departure from linear interpolation that is "
        "kept; the second axis: 0 in gaps inside the sequence, 1 in gaps reaching its first or last frame")

    @model_validator(mode="after")
    def _consistent(self) -> GapBlendConfig:
        spans = self.span_seconds
        if not spans or spans[0] <= 0 or any(b <= a for a, b in zip(spans, spans[1:])):
            raise ValueError(f"span_seconds must be positive and increasing, got {spans}")
        shape = np.shape(self.shares)
        if len(shape) != 3 or shape[1:] != (2, len(spans)):
            raise ValueError(f"shares must be (joints, 2, {len(spans)}), got {shape}")
        if not ((np.asarray(self.shares) >= 0) & (np.asarray(self.shares) <= 1)).all():
            raise ValueError("shares must lie in [0, 1]")
        return self

    @property
    def bin_count(self) -> int:
        return 2 * len(self.span_seconds)

    def bins(self, mask: np.ndarray, fps: float) -> np.ndarray:
        """The bin of each (..., T, J) entry, as a flat index into a joint's (2, span bins) shares; observed entries
        get -1."""
        seen = np.asarray(mask, bool)
        spans = len(self.span_seconds)
        span = np.searchsorted(np.asarray(self.span_seconds), interpolation_span(seen) / fps, side="left")
        before = np.logical_or.accumulate(seen, axis=-2)
        after = np.flip(np.logical_or.accumulate(np.flip(seen, axis=-2), axis=-2), axis=-2)
        index = ~(before & after) * spans + np.minimum(span, spans - 1)
        return np.where(seen, -1, index)

    def shift(self, repaired: np.ndarray, values: np.ndarray, mask: np.ndarray, fps: float) -> np.ndarray:
        """What the blend adds to repairs (B, T, J, 3) of ``values`` seen under ``mask`` (B, T, J) at ``fps``."""
        linear = interpolate_missing(values, mask)
        index = self.bins(mask, fps)
        shares = np.asarray(self.shares, np.float64).reshape(len(self.shares), -1)
        joint = np.broadcast_to(np.arange(shares.shape[0]), index.shape)
        keep = np.where(index >= 0, shares[joint, np.maximum(index, 0)], 1.0)
        return ((keep - 1.0)[..., None] * (repaired - linear)).astype(np.float32)
