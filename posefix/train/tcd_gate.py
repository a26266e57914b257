"""Fit a Refiner's TCD gate on validation windows (never the test split): the data set's validation split, or the
train-split files the Refiner held out of its training.

The predictors fitted on forecast every validation window; the Refiner refines each forecast (with its horizon
blend) and TCD forecasts the same observation. At each future frame the windows are binned by the size of the
Refiner's whole correction of the forecast (quantiles over every predictor's windows): it is the sign of a weak
predictor that the Refiner sees without being told which one made the forecast. The bins' shares of the way to TCD's
forecast, among evenly spaced ones from 0 to 1, are chosen together: of the combinations that leave no predictor, over
all its windows, worse than its refined forecast alone, the one whose worst predictor has the lowest error relative
to the better of the refined forecast and TCD's (ties: the lowest mean over predictors). For each predictor fitted
on, the gate also keeps shares of its own (the one with its lowest error at each frame, 0 included), used when the
caller names the predictor (a Pipeline does).
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import torch
from pydantic import ConfigDict, Field

from posefix.errors import PosefixInputError
from posefix.hub import WEIGHTS, resolve, sha256_of
from posefix.models.refiner import BLEND_STEP, GATE_STEP, Refiner, TCDGate, correction_size, gate_share
from posefix.models.tcd import TCD
from posefix.stages import predictor_key
from posefix.train.forecasts import FAMILY, forecast_sources
from posefix.train.horizon_blend import RefinerStepFitConfig, refiner_validation_windows
from posefix.train.progress import TrainingProgress


class FitTCDGateConfig(RefinerStepFitConfig):
    model_config = ConfigDict(extra="forbid")

    tcd: str = Field(description="the TCD forecaster to move toward (name or folder)")
    bins: int = Field(3, ge=1, le=4, description="correction-size bins at each future frame (quantiles over the windows); "
                      "every combination of their shares is tried")


def errors_toward_tcd(refined: np.ndarray, tcd: np.ndarray, truth: np.ndarray, shares: np.ndarray) -> np.ndarray:
    """(N, F, J, 3) refined forecasts -> (N, shares, F) mm: each window's error (mean over joints) at each share of
    the way from the refined forecast to TCD's."""
    return np.stack([np.linalg.norm(refined + w * (tcd - refined) - truth, axis=-1).mean(axis=-1) for w in shares], axis=1)


def choose_gate(refined: dict[str, np.ndarray], sizes: dict[str, np.ndarray], tcd: np.ndarray, truth: np.ndarray,
                bins: int, shares: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, list[float]]]:
    """Edges (bins - 1, F), shares (bins, F) and, per predictor, its error with the gate relative to the better of
    refined and TCD alone at each frame (over all its windows). ``sizes``: per predictor, (N, F) mm, the size of the
    Refiner's whole correction (posefix.models.refiner.correction_size)."""
    frames = truth.shape[1]
    pooled = np.concatenate(list(sizes.values()))
    edges = np.quantile(pooled, np.linspace(0, 1, bins + 1)[1:-1], axis=0) if bins > 1 else np.zeros((0, frames))
    combos = np.array(list(itertools.product(range(len(shares)), repeat=bins)))  # (C, bins) share indices
    chosen = np.zeros((bins, frames))
    errors = {name: errors_toward_tcd(r, tcd, truth, shares) for name, r in refined.items()}
    for f in range(frames):
        error_by_combo, ends = [], []  # per predictor, (C,): its mean error with each combination; (2,): at shares 0, 1
        for name, r in refined.items():
            where = np.searchsorted(edges[:, f], sizes[name][:, f], side="right")
            error = errors[name][:, :, f]  # (N, shares)
            by_bin = np.stack([error[where == b].sum(axis=0) for b in range(bins)]) / len(r)
            error_by_combo.append(by_bin[np.arange(bins), combos].sum(axis=1))
            ends.append([error[:, 0].mean(), error[:, -1].mean()])
        error_by_combo, ends = np.stack(error_by_combo), np.maximum(np.asarray(ends), 1e-9)
        ratio = error_by_combo / ends.min(axis=1, keepdims=True)
        kept = (error_by_combo / ends[:, :1]).max(axis=0).round(4) <= 1.0  # no predictor worse than refined alone
        best = np.lexsort((ratio.mean(axis=0), ratio.max(axis=0).round(4), ~kept))[0]
        chosen[:, f] = shares[combos[best]]
    ratios = {}
    for name, r in refined.items():
        share = gate_share(edges, chosen, sizes[name])[..., None, None]
        gated = np.linalg.norm(r + share * (tcd - r) - truth, axis=-1).mean(axis=(0, 2))
        better = np.minimum(np.linalg.norm(r - truth, axis=-1).mean(axis=(0, 2)),
                            np.linalg.norm(tcd - truth, axis=-1).mean(axis=(0, 2)))
        ratios[name] = (gated / np.maximum(better, 1e-9)).round(4).tolist()
    return edges, chosen, ratios


def choose_predictor_shares(refined: dict[str, np.ndarray], tcd: np.ndarray, truth: np.ndarray,
                            shares: np.ndarray) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Per predictor, at each future frame, the share of the way from its refined forecast to TCD's with its lowest
    mean error (the smallest such share; 0 keeps the refined forecast), and that error relative to the better of
    refined and TCD alone."""
    chosen, ratios = {}, {}
    for name, r in refined.items():
        error = errors_toward_tcd(r, tcd, truth, shares).mean(axis=0)  # (shares, F)
        best = error.argmin(axis=0)
        chosen[name] = shares[best].round(4).tolist()
        better = np.maximum(np.minimum(error[0], error[-1]), 1e-9)
        ratios[name] = (error[best, np.arange(error.shape[1])] / better).round(4).tolist()
    return chosen, ratios


def predictor_keys(names: list[str], skeleton: str) -> dict[str, str]:
    """The key (posefix.stages.predictor_key) of each forecast source a Pipeline could name: a built-in or
    MODULE:FACTORY predictor's own; a family forecast's name."""
    from posefix.adapters.wrap import load_predictor

    return {name: name if name in FAMILY else predictor_key(load_predictor(name, skeleton=skeleton)) for name in names}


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
    whole = base.without(BLEND_STEP)
    blend = base.correction_kept()[:, None, None]
    refined, sizes = {}, {}
    for name, forecast in sources.items():
        raw = forecast(past, truth, rng)
        corrected = whole.refine(past, raw, seed=config.seed).positions
        sizes[name] = correction_size(raw, corrected)
        refined[name] = raw + blend * (corrected - raw)  # one chunk: the blend scales the correction frame by frame
        bar.update(1, float(np.linalg.norm(refined[name][:, -1] - truth[:, -1], axis=-1).mean()))
    bar.close()
    grid = np.linspace(0.0, 1.0, config.shares)
    edges, shares, ratios = choose_gate(refined, sizes, tcd_forecast, truth, config.bins, grid)
    own, own_ratios = choose_predictor_shares(refined, tcd_forecast, truth, grid)
    keys = predictor_keys(list(sources), base.skeleton)
    record = {"windows": described,
              "forecasts": list(sources), "error_ratio_to_better_by_frame": ratios,
              "error_ratio_to_better_by_frame_own_shares": own_ratios, "predictor_keys": keys,
              "wall_time_s": round(time.time() - start, 1), "tcd": str(config.tcd)}
    gate = TCDGate(tcd=str(config.tcd), tcd_sha256=sha256_of(tcd_folder / WEIGHTS), edges=edges.tolist(),
                   shares=shares.tolist(), predictors={keys[name]: row for name, row in own.items()}, fitted_on=record)
    model = Refiner(base.config.model_copy(update={"tcd_gate": gate}), base.network)
    return model.save_pretrained(Path(config.out))
