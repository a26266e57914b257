"""The canonical sequence: positions in mm, an observation mask, a frame rate, a skeleton."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from posefix import skeletons
from posefix.validate import check_confidence, check_fps, check_mask, check_positions


@dataclass
class Sequence:
    """One motion: ``positions`` (T, J, 3) float32 mm, root-relative, y up.

    ``mask`` (T, J) is True where a joint is observed; positions under a False
    mask are NaN. ``extras`` carries any other arrays of a file unchanged.
    """

    positions: np.ndarray
    fps: float
    skeleton: str
    mask: np.ndarray | None = None
    confidence: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        skeletons.get(self.skeleton)
        self.positions = check_positions(self.positions, self.skeleton)
        if self.positions.ndim != 3:
            raise ValueError(f"a Sequence holds one motion (frames, joints, 3), got {self.positions.shape}")
        self.fps = check_fps(self.fps)
        self.mask = check_mask(self.mask, self.positions)
        self.confidence = check_confidence(self.confidence, self.mask)
        # One representation of "missing": NaN under a False mask.
        self.positions = np.where(self.mask[..., None], self.positions, np.nan).astype(np.float32)

    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def missing_fraction(self) -> float:
        return float(1.0 - self.mask.mean())

    def with_positions(self, positions: np.ndarray, mask: np.ndarray | None = None, **changes) -> "Sequence":
        """A copy with new positions (and mask); other fields and extras kept."""
        return replace(self, positions=positions, mask=mask, extras=dict(self.extras), **changes)
