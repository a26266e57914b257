"""Fit a Refiner's TCD gate on validation windows (never the test split): the data set's validation split, or the
train-split files the Refiner held out of its training.

The predictors fitted on forecast every validation window; the Refiner refines each forecast (with its horizon
blend) and TCD forecasts the same observation. At each future frame the windows are binned by how far the refined
forecast is from TCD's (quantiles of that distance over every predictor's windows), and each bin gets the share of
the way to TCD's forecast, among evenly spaced ones from 0 to 1, whose worst error relative to the better of its two
ends (the refined forecast, TCD's), over the predictors with windows in the bin, is lowest: a weak predictor's
forecasts, far from TCD's, move to TCD's, and close ones are averaged with it where that beats both.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import ConfigDict, Field

from posefix.errors import PosefixInputError
from posefix.hub import WEIGHTS, resolve, sha256_of
from posefix.models.refiner import GATE_STEP, Refiner, TCDGate, gate_share
from posefix.models.tcd import TCD
from posefix.train.forecasts import forecast_sources
from posefix.train.horizon_blend import RefinerStepFitConfig, refiner_validation_windows
from posefix.train.progress import TrainingProgress


class FitTCDGateConfig(RefinerStepFitConfig):
    model_config = ConfigDict(extra="forbid")

    tcd: str = Field(description="the TCD forecaster to move toward (name or folder)")
    bins: int = Field(4, ge=1, description="disagreement bins at each future frame (quantiles over the windows)")


def choose_gate(refined: dict[str, np.ndarray], tcd: np.ndarray, truth: np.ndarray, bins: int,
                shares: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, list[float]]]:
    """Edges (bins - 1, F), shares (bins, F) and, per predictor, its error with the gate relative to the better of
    refined and TCD alone at each frame (over all its windows)."""
    distance = {name: np.linalg.norm(r - tcd, axis=-1).mean(axis=-1) for name, r in refined.items()}  # (N, F)
    frames = truth.shape[1]
    pooled = np.concatenate(list(distance.values()))
    edges = np.quantile(pooled, np.linspace(0, 1, bins + 1)[1:-1], axis=0) if bins > 1 else np.zeros((0, frames))
    chosen = np.zeros((bins, frames))
    for f in range(frames):
        worst = np.zeros((bins, len(shares)))
        for name, r in refined.items():
            where = np.searchsorted(edges[:, f], distance[name][:, f], side="right")
            for b in range(bins):
                rows = where == b
                if rows.any():
                    error = np.stack([np.linalg.norm(r[rows, f] + w * (tcd[rows, f] - r[rows, f]) - truth[rows, f],
                                                     axis=-1).mean() for w in shares])
                    worst[b] = np.maximum(worst[b], error / max(min(error[0], error[-1]), 1e-9))
        chosen[:, f] = shares[worst.argmin(axis=1)]
    ratios = {}
    for name, r in refined.items():
        share = gate_share(edges, chosen, distance[name])[..., None, None]
        gated = np.linalg.norm(r + share * (tcd - r) - truth, axis=-1).mean(axis=(0, 2))
        best = np.minimum(np.linalg.norm(r - truth, axis=-1).mean(axis=(0, 2)), np.linalg.norm(tcd - truth, axis=-1).mean(axis=(0, 2)))
        ratios[name] = (gated / np.maximum(best, 1e-9)).round(4).tolist()
    return edges, chosen, ratios


def fit_tcd_gate(config: FitTCDGateConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    start = time.time()
    base = Refiner.from_pretrained(config.model).without(GATE_STEP)
    tcd_folder = resolve(config.tcd, "tcd")
    tcd = TCD.from_pretrained(tcd_folder)
    if tcd.skeleton != base.skeleton or abs(tcd.fps - base.fps) > 1e-6:
        raise PosefixInputError(f"the TCD is for {tcd.skeleton} at {tcd.fps} fps, the Refiner for {base.skeleton} at {base.fps} fps")
    past, truth, described = refiner_validation_windows(base, config.data, config.stride, "gate")
    rng = np.random.default_rng(config.seed)
    sources = forecast_sources(config.forecasts, base.skeleton)
    bar = TrainingProgress(len(sources) + 1, enabled=progress, unit=" mm", quantity="error at the last frame",
                           label="forecasting for the TCD gate")
    tcd_forecast = tcd.forecast(past, horizon=truth.shape[1], seed=config.seed).positions
    bar.update(1, float(np.linalg.norm(tcd_forecast[:, -1] - truth[:, -1], axis=-1).mean()))
    refined = {}
    for name, forecast in sources.items():
        refined[name] = base.refine(past, forecast(past, truth, rng), seed=config.seed).positions
        bar.update(1, float(np.linalg.norm(refined[name][:, -1] - truth[:, -1], axis=-1).mean()))
    bar.close()
    edges, shares, ratios = choose_gate(refined, tcd_forecast, truth, config.bins, np.linspace(0.0, 1.0, config.shares))
    record = {"windows": described,
              "forecasts": list(sources), "error_ratio_to_better_by_frame": ratios,
              "wall_time_s": round(time.time() - start, 1), "tcd": str(config.tcd)}
    gate = TCDGate(tcd=str(config.tcd), tcd_sha256=sha256_of(tcd_folder / WEIGHTS), edges=edges.tolist(),
                   shares=shares.tolist(), fitted_on=record)
    model = Refiner(base.config.model_copy(update={"tcd_gate": gate}), base.network)
    return model.save_pretrained(Path(config.out))
