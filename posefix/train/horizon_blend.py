"""Fit a Refiner's horizon blend on validation windows (never the test split): the data set's validation split, or
the train-split files the Refiner held out of its training.

At each future frame the blend keeps a share of the Refiner's correction: the share, among evenly spaced
ones from 0 to 1, whose worst error relative to the predictor alone, over the predictors fitted on, is
lowest. A horizon where refining helps no predictor keeps the forecast; one where it helps every
predictor keeps all of the correction.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, Field

from posefix.errors import PosefixInputError
from posefix.io.dataset import windows
from posefix.models.refiner import BLEND_STEP, Refiner
from posefix.train.forecasts import forecast_sources
from posefix.train.progress import TrainingProgress
from posefix.train.windows import validation_sequences


class RefinerStepFitConfig(BaseModel):
    """What fitting one of a Refiner's steps on validation windows is configured with (the blend, the TCD gate)."""

    model: str = Field(description="the Refiner to fit the step for (name or folder)")
    out: str = Field(description="folder for the Refiner with the fitted step")
    data: str | None = None
    forecasts: list[str] = Field(["zero-velocity", "constant-velocity", "mlp"],
                                 description="the predictors fitted on (posefix.train.forecasts.FAMILY, 'mlp', MODULE:FACTORY)")
    stride: int = Field(25, ge=1, description="frames between the validation windows")
    shares: int = Field(21, ge=2, description="shares tried at each future frame (per bin), evenly spaced from 0 to 1")
    seed: int = 0
    threads: int | None = None


class FitHorizonBlendConfig(RefinerStepFitConfig):
    pass


def choose_blend(forecasts: dict[str, np.ndarray], refined: dict[str, np.ndarray], truth: np.ndarray,
                 shares: np.ndarray) -> tuple[np.ndarray, dict[str, list[float]]]:
    """Per future frame the share with the lowest worst ratio of error (refined with that share / the predictor
    alone) over the predictors: (F,) shares and, per predictor, that ratio at each frame."""
    ratios = {}
    for name, forecast in forecasts.items():
        correction = refined[name] - forecast
        error = np.stack([np.linalg.norm(forecast + w * correction - truth, axis=-1).mean(axis=(0, 2)) for w in shares])
        ratios[name] = error / np.maximum(error[:1], 1e-9)  # (shares, F)
    worst = np.max(np.stack(list(ratios.values())), axis=0)
    chosen = worst.argmin(axis=0)
    frames = np.arange(truth.shape[1])
    return shares[chosen], {name: ratio[chosen, frames].round(4).tolist() for name, ratio in ratios.items()}


def refiner_validation_windows(refiner: Refiner, data: str | None, stride: int, fitted: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Observed and future frames of validation windows for fitting one of ``refiner``'s steps, and what they are."""
    found = validation_sequences(data, refiner.skeleton, refiner.fps, refiner.config.training.get("held_out", []))
    if found is None:
        raise PosefixInputError(f"{refiner.skeleton} has no validation split and this Refiner held no train-split file out "
                                f"of its training; the {fitted} is fitted on motion the Refiner has not fitted (train it "
                                "with held_out files)")
    sequences, where = found
    observed, future = refiner.config.observed, refiner.config.future
    clean = windows(sequences, observed + future, stride)
    return (clean[:, :observed], clean[:, observed:],
            f"{len(clean)} windows of {where} ({observed} + {future} frames, stride {stride})")


def fit_horizon_blend(config: FitHorizonBlendConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    start = time.time()
    source = Refiner.from_pretrained(config.model)
    base = source.without(BLEND_STEP)
    past, truth, described = refiner_validation_windows(base, config.data, config.stride, "blend")
    rng = np.random.default_rng(config.seed)
    sources = forecast_sources(config.forecasts, base.skeleton)
    bar = TrainingProgress(len(sources), enabled=progress, unit=" mm", quantity="refined error at the last frame",
                           label="refining for the horizon blend")
    forecasts, refined = {}, {}
    for name, forecast in sources.items():
        forecasts[name] = forecast(past, truth, rng)
        refined[name] = base.refine(past, forecasts[name], seed=config.seed).positions
        bar.update(1, float(np.linalg.norm(refined[name][:, -1] - truth[:, -1], axis=-1).mean()))
    bar.close()
    blend, ratios = choose_blend(forecasts, refined, truth, np.linspace(0.0, 1.0, config.shares))
    record = {"fitted_on": described,
              "forecasts": list(sources), "error_ratio_by_frame": ratios, "wall_time_s": round(time.time() - start, 1),
              "refiner": str(config.model)}
    training = dict(base.config.training, horizon_blend=record)
    model = Refiner(base.config.model_copy(update={"horizon_blend": [float(w) for w in blend], "training": training}),
                    base.network)
    return model.save_pretrained(Path(config.out))
