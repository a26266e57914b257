"""TCD, temporal cascaded diffusion: a forecaster that also reads incomplete and noisy observations.

Two blocks, each a conditional diffusion model:

- the short-term block (a Repairer over observed + K future frames, the K
  always missing in training) repairs the observation and predicts the first
  K future frames;
- the long-term block (a Refiner over observed + all future frames) predicts
  the whole horizon from the repaired observation, read together with the mean
  of the short-term samples (held after frame K) as its first guess.

Horizons longer than the long-term block's are forecast autoregressively: the
forecast so far becomes the observation of the next pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from posefix.errors import PosefixInputError
from posefix.models.base import FORMAT_VERSION, PretrainedModel
from posefix.models.refiner import Refiner, RefinerConfig
from posefix.models.repairer import Repairer, RepairerConfig
from posefix.validate import check_mask, check_positions


class TCDConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format_version: int = FORMAT_VERSION
    kind: str = "tcd"
    skeleton: str = "cmu25"
    fps: float = Field(25.0, gt=0)
    observed: int = Field(50, ge=2)
    future: int = Field(25, ge=1)
    short_frames: int = Field(5, description="K: future frames the short-term block predicts")
    short: RepairerConfig
    long: RefinerConfig
    default_samples: int = Field(5, ge=1)
    weights_sha256: str | None = None
    training: dict = Field(default_factory=dict, description="how the weights were made")


@dataclass
class ForecastResult:
    """``positions`` (B, H, J, 3) mm: the deployable forecast (mean of the samples);
    ``samples`` (S, B, H, J, 3); ``repaired`` (B, O, J, 3): the observation as the short-term block repaired it."""

    positions: np.ndarray
    samples: np.ndarray
    repaired: np.ndarray


class TCD(PretrainedModel, kind="tcd", config=TCDConfig):
    """A ``Predictor`` (``predict``) and, with masks and samples, ``forecast``.

    >>> tcd = TCD.from_pretrained("cmu25")
    >>> out = tcd.forecast(observed, horizon=25)   # NaN marks missing joints
    >>> out.positions, out.samples
    """

    name = "tcd"
    reads_missing = True  # Pipeline hands it incomplete observations with their mask

    def __init__(self, config: TCDConfig, network: torch.nn.ModuleDict | None = None):
        self.config = config
        self.skeleton, self.fps, self.observed_frames = config.skeleton, config.fps, config.observed
        self.short = Repairer(config.short, None if network is None else network["short"])
        self.long = Refiner(config.long, None if network is None else network["long"])
        # One module holding both blocks, so the weights live in one safetensors file.
        self.network = torch.nn.ModuleDict({"short": self.short.network, "long": self.long.network})



    def forecast(self, observed, mask=None, *, horizon: int = 25, samples: int | None = None, steps: int | None = None,
                 seed: int | None = None) -> ForecastResult:
        """Forecast ``horizon`` frames from (B, T, J, 3) or (T, J, 3) mm observations at the model's
        rate (T >= 1; the last ``observed`` frames are read, fewer are padded as missing). Values
        under a False ``mask`` are ignored and may be NaN; with no mask, NaN marks missing."""
        values = check_positions(observed, self.skeleton, name="observed")
        seen = check_mask(mask, values)
        if int(horizon) < 1:
            raise PosefixInputError(f"horizon must be at least 1 frame, got {horizon}")
        samples = self.config.default_samples if samples is None else int(samples)
        if samples < 1:
            raise PosefixInputError(f"samples must be at least 1, got {samples}")
        single = values.ndim == 3
        if single:
            values, seen = values[None], seen[None]
        values, seen = _last_window(values, seen, self.config.observed)
        if not seen.any(axis=(1, 2)).all():
            raise PosefixInputError("an observation has every joint missing in every frame; there is nothing to forecast from")
        generator_seed = seed
        k, o = self.config.short_frames, self.config.observed
        blank = np.full(values.shape[:1] + (k,) + values.shape[2:], np.nan, np.float32)
        short = self.short.repair(np.concatenate([values, blank], axis=1),
                                  np.concatenate([seen, np.zeros(blank.shape[:3], bool)], axis=1),
                                  samples=samples, steps=steps, seed=generator_seed)
        repaired, short_mean = short.positions[:, :o], short.positions[:, o:]
        context, first_guess = repaired, short_mean
        pieces, produced = [], 0
        while produced < horizon:
            hint = np.concatenate([first_guess, np.repeat(first_guess[:, -1:], self.config.future - k, axis=1)], axis=1)
            draws = self.long.refine(context, hint, strength=1.0, steps=steps, samples=samples,
                                     seed=None if seed is None else seed + 1 + produced).samples
            pieces.append(draws)
            produced += draws.shape[2]
            context = np.concatenate([context, draws.mean(axis=0)], axis=1)[:, -o:]
            if produced < horizon:  # the next pass starts from a short-term forecast of the new context
                nxt = self.short.repair(np.concatenate([context, blank], axis=1),
                                        np.concatenate([np.ones(context.shape[:3], bool), np.zeros(blank.shape[:3], bool)], axis=1),
                                        samples=samples, steps=steps, seed=None if seed is None else seed + 2 + produced)
                first_guess = nxt.positions[:, o:]
        draws = np.concatenate(pieces, axis=2)[:, :, :horizon].astype(np.float32)
        result = ForecastResult(positions=draws.mean(axis=0), samples=draws, repaired=repaired.astype(np.float32))
        if single:
            result = ForecastResult(result.positions[0], result.samples[:, 0], result.repaired[0])
        return result

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        """The ``Predictor`` call: complete observations in, the deployable forecast out."""
        array = observed.detach().cpu().numpy() if torch.is_tensor(observed) else np.asarray(observed)
        out = self.forecast(array, horizon=horizon).positions
        return torch.from_numpy(out).to(observed.dtype) if torch.is_tensor(observed) else torch.from_numpy(out)


def _last_window(values: np.ndarray, seen: np.ndarray, frames: int):
    """The last ``frames`` frames; a shorter observation is padded as missing before its first frame."""
    if values.shape[1] >= frames:
        return values[:, -frames:], seen[:, -frames:]
    pad = frames - values.shape[1]
    values = np.concatenate([np.full((len(values), pad) + values.shape[2:], np.nan, np.float32), values], axis=1)
    seen = np.concatenate([np.zeros((len(seen), pad, seen.shape[2]), bool), seen], axis=1)
    return values, seen


def pretrained_tcd(skeleton: str = "cmu25", fps: float = 25.0) -> TCD:
    """Factory for ``--predictor tcd``: the shipped TCD for ``skeleton``."""
    model = TCD.from_pretrained(skeleton)
    if abs(model.fps - fps) > 1e-6:
        raise PosefixInputError(f"the shipped TCD runs at {model.fps} fps; the input is at {fps} fps")
    return model
