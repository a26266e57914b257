"""The interfaces a Pipeline joins: a repair stage, a predictor, a refine stage.

A repair stage fills missing joints (and may clean noisy ones) of observed
frames; a predictor forecasts future frames from complete observed frames; a
refine stage moves a forecast toward realistic motion given the observation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from posefix.errors import PosefixInputError
from posefix.validate import check_confidence, check_fps, check_mask, check_positions


@dataclass
class RepairResult:
    """``positions`` (B, T, J, 3) mm, complete; ``uncertainty`` (B, T, J) mm or None."""

    positions: np.ndarray
    uncertainty: np.ndarray | None = None
    samples: np.ndarray | None = None  # (S, B, T, J, 3) when the stage is stochastic


class RepairStage(ABC):
    """Base of every ``pre`` stage. Subclasses implement ``repair_batch``."""

    name: str = "repair"
    skeleton: str | None = None  # None: works on any skeleton
    fps: float | None = None  # None: works at any frame rate

    @abstractmethod
    def repair_batch(self, positions: np.ndarray, mask: np.ndarray, confidence: np.ndarray | None = None) -> RepairResult:
        """positions (B, T, J, 3) float32 (NaN where missing), mask (B, T, J) -> complete positions."""

    def repair(self, positions, mask=None, *, confidence=None, fps=None, seed=None) -> RepairResult:
        """Repair (T, J, 3) or (B, T, J, 3) positions; with no mask, NaN marks missing joints.

        ``fps`` is the input's rate: a stage made for one rate (``fps`` set on the class) refuses
        another, a stage with ``fps = None`` works at any. ``seed`` fixes a stochastic stage's draws
        (a deterministic one has none to fix).
        """
        if fps is not None and self.fps is not None and abs(check_fps(fps) - float(self.fps)) > 1e-6:
            raise PosefixInputError(f"{type(self).__name__} works at {self.fps:g} fps, the input is at {fps} fps; "
                                    "resample it first (posefix.io.resample)")
        values = check_positions(positions, self.skeleton, min_frames=2)
        single = values.ndim == 3
        observed = check_mask(mask, values)
        conf = check_confidence(confidence, observed)
        if single:
            values, observed = values[None], observed[None]
            conf = None if conf is None else conf[None]
        result = self.repair_batch(values, observed, conf)
        if single:
            result = RepairResult(
                positions=result.positions[0],
                uncertainty=None if result.uncertainty is None else result.uncertainty[0],
                samples=None if result.samples is None else result.samples[:, 0],
            )
        return result


class RefineStage(ABC):
    """Base of every ``post`` stage."""

    name: str = "refine"
    skeleton: str | None = None
    fps: float | None = None

    @abstractmethod
    def refine_batch(self, observed: np.ndarray, forecast: np.ndarray) -> np.ndarray:
        """observed (B, O, J, 3) complete, forecast (B, H, J, 3) -> refined (B, H, J, 3)."""


@runtime_checkable
class Predictor(Protocol):
    """Anything that forecasts: declares its skeleton, frame rate and how many observed frames it reads."""

    skeleton: str
    fps: float
    observed_frames: int

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        """(B, O, J, 3) mm, complete, O >= observed_frames -> (B, horizon, J, 3) mm."""
        ...
