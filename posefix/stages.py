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
from posefix.validate import check_confidence, check_fps, check_mask, check_output, check_positions, check_seed


@dataclass
class RepairResult:
    """``positions`` (B, T, J, 3) mm, complete; ``uncertainty`` (B, T, J) mm or None."""

    positions: np.ndarray
    uncertainty: np.ndarray | None = None
    samples: np.ndarray | None = None  # (S, B, T, J, 3) when the stage is stochastic


class RepairStage(ABC):
    """Base of every ``pre`` stage. Subclasses implement ``repair_batch`` (or override ``repair`` whole).

    Every stage has the same entry, ``repair(positions, mask=None, *, confidence=None, fps=None, seed=None,
    **options)``, and declares what it can do in class attributes that the Pipeline and the benchmark read:
    ``denoises`` (``denoise=True`` lets observed joints move), ``reports_uncertainty`` (the result's
    ``uncertainty``), ``stochastic`` (it draws samples; ``seed`` fixes them), ``reads_rate`` (``repair_batch``
    is told the input's rate as ``fps=``) and ``options`` (the keyword options it takes beyond the common ones).
    """

    name: str = "repair"
    skeleton: str | None = None  # None: works on any skeleton
    fps: float | None = None  # None: works at any frame rate
    denoises: bool = False
    reports_uncertainty: bool = False
    stochastic: bool = False
    reads_rate: bool = False  # repair_batch takes the input's rate as fps=
    options: tuple[str, ...] = ()

    @abstractmethod
    def repair_batch(self, positions: np.ndarray, mask: np.ndarray, confidence: np.ndarray | None = None) -> RepairResult:
        """positions (B, T, J, 3) float32 (NaN where missing), mask (B, T, J) -> complete positions."""

    def for_stream(self) -> RepairStage:
        """The stage as ``posefix.Stream`` runs it, one window a frame: settings that cut the latency where the stage
        has any (the Repairer's projection sweeps), else the stage itself."""
        return self

    def check_options(self, options: dict) -> None:
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            takes = f"; it takes {', '.join(self.options)}" if self.options else ""
            raise PosefixInputError(f"{type(self).__name__} has no option {', '.join(map(repr, unknown))}{takes}")

    def check_rate(self, fps) -> None:
        """A stage made for one rate (``fps`` set) refuses input at another."""
        if fps is not None and self.fps is not None and abs(check_fps(fps) - float(self.fps)) > 1e-6:
            raise PosefixInputError(f"{type(self).__name__} works at {self.fps:g} fps, the input is at {fps:g} fps; "
                                    "resample it first (posefix.io.resample)")

    def repair(self, positions, mask=None, *, confidence=None, fps=None, seed=None, **options) -> RepairResult:
        """Repair (T, J, 3) or (B, T, J, 3) positions; with no mask, NaN marks missing joints.

        ``fps`` is the input's rate: a stage made for one rate (``fps`` set on the class) refuses
        another, a stage with ``fps = None`` works at any. ``seed`` fixes a stochastic stage's draws
        (a deterministic one has none to fix).
        """
        self.check_options(options)
        self.check_rate(fps)
        check_seed(seed)
        values = check_positions(positions, self.skeleton, min_frames=2)
        single = values.ndim == 3
        observed = check_mask(mask, values)
        conf = check_confidence(confidence, observed)
        if single:
            values, observed = values[None], observed[None]
            conf = None if conf is None else conf[None]
        if not observed.any(axis=(1, 2)).all():
            raise PosefixInputError("a sequence has every joint missing in every frame; there is nothing to repair from")
        if self.reads_rate:
            options = {**options, "fps": None if fps is None else check_fps(fps)}
        result = self.repair_batch(values, observed, conf, **options)  # a stage that declares options takes them here
        check_output(result.positions, type(self).__name__, values.shape)
        if single:
            result = RepairResult(
                positions=result.positions[0],
                uncertainty=None if result.uncertainty is None else result.uncertainty[0],
                samples=None if result.samples is None else result.samples[:, 0],
            )
        return result


@dataclass
class RefineResult:
    """``positions`` (B, H, J, 3) mm: the refined forecast (the mean of the samples of a stochastic stage);
    ``samples`` (S, B, H, J, 3) when the stage is stochastic."""

    positions: np.ndarray
    samples: np.ndarray | None = None


class RefineStage(ABC):
    """Base of every ``post`` stage. Subclasses implement ``refine_batch`` (or override ``refine`` whole).

    Every stage has the same entry, ``refine(observed, forecast, *, fps=None, seed=None, **options)``, and
    declares ``stochastic`` and ``options`` as a repair stage does.
    """

    name: str = "refine"
    skeleton: str | None = None
    fps: float | None = None
    stochastic: bool = False
    options: tuple[str, ...] = ()

    @abstractmethod
    def refine_batch(self, observed: np.ndarray, forecast: np.ndarray) -> np.ndarray:
        """observed (B, O, J, 3) complete, forecast (B, H, J, 3) -> refined (B, H, J, 3)."""

    check_options = RepairStage.check_options
    check_rate = RepairStage.check_rate

    def check_call(self, observed, forecast, fps, seed, options) -> tuple[np.ndarray, np.ndarray, bool, int | None]:
        """What every ``refine`` checks first: options, rate and seed; observed and forecast as batches
        (B, O, J, 3) / (B, H, J, 3), and whether they came as one sequence; returns them and the seed."""
        self.check_options(options)
        self.check_rate(fps)
        seed = check_seed(seed)
        obs = check_positions(observed, self.skeleton, allow_nan=False, name="observed")
        fut = check_positions(forecast, self.skeleton, allow_nan=False, name="forecast")
        single = obs.ndim == 3
        if single != (fut.ndim == 3):
            raise PosefixInputError(f"observed {obs.shape} and forecast {fut.shape} must both be batched or both not")
        if len(obs) != len(fut) and not single:
            raise PosefixInputError(f"observed has {len(obs)} sequences but forecast has {len(fut)}")
        return (obs[None], fut[None], True, seed) if single else (obs, fut, False, seed)

    def refine(self, observed, forecast, *, fps=None, seed=None, **options) -> RefineResult:
        """Refine ``forecast`` (B, H, J, 3) given the complete ``observed`` frames (B, O, J, 3), mm; (T, J, 3) too."""
        obs, fut, single, _ = self.check_call(observed, forecast, fps, seed, options)
        refined = np.asarray(self.refine_batch(obs, fut), dtype=np.float32)
        check_output(refined, type(self).__name__, fut.shape)
        return RefineResult(refined[0] if single else refined)


@runtime_checkable
class Predictor(Protocol):
    """Anything that forecasts: declares its skeleton, frame rate and how many observed frames it reads."""

    skeleton: str
    fps: float
    observed_frames: int

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        """(B, O, J, 3) mm, complete, O >= observed_frames -> (B, horizon, J, 3) mm."""
        ...


def predictor_key(predictor) -> str:
    """How a refine stage fitted per predictor names one: its ``name`` (else its class's), and for a model that
    records the sha256 of its weights, the first 12 hex digits of it (the same network with other weights is
    another predictor)."""
    name = getattr(predictor, "name", None) or type(predictor).__name__
    weights = getattr(getattr(predictor, "config", None), "weights_sha256", None)
    return f"{name}@{weights[:12]}" if isinstance(weights, str) and weights else str(name)


@runtime_checkable
class MaskAwarePredictor(Predictor, Protocol):
    """A predictor that reads incomplete observations itself (TCD): with ``reads_missing`` True, a Pipeline
    without a repair stage hands it the observation and its mask instead of refusing missing joints.

    ``forecast(positions (B, T, J, 3) with NaN, mask (B, T, J), horizon=H, seed=None)`` returns an object with
    ``positions`` (B, H, J, 3), the forecast, and ``repaired`` (B, F, J, 3), the last F observed frames as the
    predictor completed them.
    """

    reads_missing: bool

    def forecast(self, positions, mask=None, *, horizon: int, seed: int | None = None):
        ...
