"""A calibrated uncertainty: the radius within which a repaired joint's true position lies with a stated probability.

The spread of a Repairer's samples ranks its errors but is far too small (its samples hardly differ). How
much too small depends on how hard the gap is: its span (posefix.baselines.interpolation_span) and how
noisy the sequence's observations are (``noise_level``). So the radius is the spread (plus 1 mm) times a
factor looked up by those two, each factor the ``coverage`` quantile of error / (spread + 1 mm) over the
repaired joints of that bin, fitted on train-split files the model never trained on
(posefix.train.calibration).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

SPREAD_FLOOR_MM = 1.0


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

    @model_validator(mode="after")
    def _shapes(self) -> UncertaintyCalibration:
        if len(self.factors) != len(self.noise_edges) or any(len(row) != len(self.span_edges) for row in self.factors):
            raise ValueError("factors must have one row per noise bin and one column per span bin")
        return self

    def radius(self, spread: np.ndarray, span: np.ndarray, level: np.ndarray) -> np.ndarray:
        """Radius (mm) from the samples' spread (mm), the gap span (frames) and the sequence's noise level (mm),
        all of one shape."""
        column = np.clip(np.searchsorted(self.span_edges, span, side="right") - 1, 0, len(self.span_edges) - 1)
        row = np.clip(np.searchsorted(self.noise_edges, level, side="right") - 1, 0, len(self.noise_edges) - 1)
        return (np.asarray(self.factors, np.float32)[row, column] * (spread + SPREAD_FLOOR_MM)).astype(np.float32)
