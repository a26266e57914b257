"""The forecasts a Refiner learns to refine: a family of predictors, drawn per training window.

Each function takes the observation (B, O, J, 3) the predictor saw, the true
future (B, F, J, 3) and a rng, and returns a forecast (B, F, J, 3) mm. The
generic Refiner sees all of them (so it does not learn one predictor's habits);
the long-term block of TCD sees only ``short-term`` (the true first frames,
perturbed as a short-term forecast is, then held).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

Forecast = Callable[[np.ndarray, np.ndarray, np.random.Generator], np.ndarray]


def _ramp(future: int) -> np.ndarray:
    return (np.arange(1, future + 1, dtype=np.float32) / future)[None, :, None, None]


def zero_velocity(obs, gt, rng):
    return np.repeat(obs[:, -1:], gt.shape[1], axis=1)


def constant_velocity(obs, gt, rng):
    steps = np.arange(1, gt.shape[1] + 1, dtype=np.float32)[None, :, None, None]
    return obs[:, -1:] + steps * (obs[:, -1:] - obs[:, -2:-1])


def damped_velocity(obs, gt, rng):
    """Velocity that decays geometrically (factor 0.8-0.97 per frame)."""
    decay = rng.uniform(0.8, 0.97, (len(obs), 1, 1, 1)).astype(np.float32)
    steps = np.arange(1, gt.shape[1] + 1, dtype=np.float32)[None, :, None, None]
    travelled = decay * (1 - decay**steps) / (1 - decay)
    return obs[:, -1:] + travelled * (obs[:, -1:] - obs[:, -2:-1])


def perturbed_truth(obs, gt, rng):
    """The true future plus a smooth per-joint drift that grows with the horizon (10-120 mm at the end)."""
    b, f, j, _ = gt.shape
    amplitude = rng.uniform(10, 120, (b, 1, 1, 1))
    phase = np.linspace(0, np.pi, f)[None, :, None, None]
    a, c = rng.standard_normal((2, b, 1, j, 3))
    drift = amplitude * _ramp(f) * (a + c * np.sin(phase)) / np.sqrt(2)
    return (gt + drift).astype(np.float32)


def time_warped_truth(obs, gt, rng):
    """The true future played 0.6-1.4 times as fast (held at its last frame when it runs out)."""
    b, f = gt.shape[:2]
    track = np.concatenate([obs[:, -1:], gt], axis=1)  # frame 0 is the last observed
    speed = rng.uniform(0.6, 1.4, b)
    where = np.clip(np.arange(1, f + 1)[None] * speed[:, None], 0, f)  # (B, F) positions on the track
    lo = np.floor(where).astype(int)
    hi = np.minimum(lo + 1, f)
    w = (where - lo)[..., None, None]
    rows = np.arange(b)[:, None]
    return ((1 - w) * track[rows, lo] + w * track[rows, hi]).astype(np.float32)


def short_term(obs, gt, rng, frames: int = 5):
    """What TCD's long-term block reads: the first ``frames`` true frames with an error growing
    over them (0-40 mm per coordinate at the last), then held."""
    b, f, j, _ = gt.shape
    sigma = rng.uniform(0, 40, (b, 1, 1, 1))
    ramp = (np.arange(1, frames + 1) / frames)[None, :, None, None]
    first = gt[:, :frames] + sigma * ramp * rng.standard_normal((b, 1, j, 3))
    return np.concatenate([first, np.repeat(first[:, -1:], f - frames, axis=1)], axis=1).astype(np.float32)


def predictor_forecast(predictor) -> Forecast:
    """A frozen predictor's own forecasts (the "retrain it" fine-tuning, and the project's forecasters)."""

    def forecast(obs, gt, rng):
        context = torch.from_numpy(np.ascontiguousarray(obs[:, -predictor.observed_frames:], dtype=np.float32))
        with torch.inference_mode():
            out = predictor.predict(context, gt.shape[1])
        return np.asarray(out.detach().cpu().numpy() if torch.is_tensor(out) else out, dtype=np.float32)

    return forecast


FAMILY: dict[str, Forecast] = {
    "zero-velocity": zero_velocity,
    "constant-velocity": constant_velocity,
    "damped-velocity": damped_velocity,
    "perturbed-truth": perturbed_truth,
    "time-warped-truth": time_warped_truth,
    "short-term": short_term,
}
# The generic Refiner's family; "mlp" (the shipped forecaster) is added when training.
GENERIC = ("zero-velocity", "constant-velocity", "damped-velocity", "perturbed-truth", "time-warped-truth", "mlp")


def forecast_sources(names, skeleton: str) -> dict[str, Forecast]:
    """Forecast sources by name: the family's (``FAMILY``), or a predictor (``mlp``, ``MODULE:FACTORY``) for ``skeleton``."""
    from posefix.adapters.wrap import load_predictor

    return {name: FAMILY[name] if name in FAMILY else predictor_forecast(load_predictor(name, skeleton=skeleton))
            for name in names}


def draw_forecasts(obs: np.ndarray, gt: np.ndarray, rng: np.random.Generator, sources: dict[str, Forecast]) -> np.ndarray:
    """One forecast per window, each from a source drawn uniformly."""
    names = list(sources)
    pick = rng.integers(len(names), size=len(obs))
    out = np.empty_like(gt)
    for index, name in enumerate(names):
        rows = np.flatnonzero(pick == index)
        if len(rows):
            out[rows] = sources[name](obs[rows], gt[rows], rng)
    return out
