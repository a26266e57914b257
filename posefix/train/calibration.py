"""Fit a Repairer's uncertainty radius on motion it never trained on (never the test split): the data set's
validation split, or the train-split files it held out.

Every benchmark pattern corrupts windows of those files; the Repairer repairs them with its default
sampler, and each factor of the radius (posefix.models.calibration) is the ``coverage`` quantile of the
repaired joints' error / base in its bin, each pattern weighed alike. With ``speed`` and ``per_joint``, the
base's exponents and joint scales come first, from a least-squares fit of the log error on the log spread,
log speed and joint, with log span and log noise level beside them: the bins take those over, or, with
``span_and_noise``, the base keeps their fitted powers too and the bins correct what is left. With
``frame_share_weight``, the span in all of that is lengthened by the share of the frame's joints missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, PositiveInt
from scipy.stats import spearmanr

from posefix.bench.repair import corrupt_windows
from posefix.corrupt import PATTERNS, check_patterns
from posefix.errors import PosefixInputError
from posefix.io.dataset import windows
from posefix.metrics import joint_errors
from posefix.models.calibration import SPEED_UNIT_MM_S, SPREAD_FLOOR_MM, UncertaintyCalibration
from posefix.models.repairer import Repairer
from posefix.train.progress import TrainingProgress
from posefix.train.windows import validation_sequences


class CalibrateUncertaintyConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: str = Field(description="the Repairer (name or folder); it is copied, never edited in place")
    out: str = Field(description="folder for the Repairer with its calibrated uncertainty")
    data: str | None = None
    patterns: list[str] = Field(list(PATTERNS), description="corruptions of the held-out windows")
    coverage: float = Field(0.9, gt=0, lt=1)
    stride: PositiveInt = Field(5, description="frames between held-out windows")
    span_edges: list[int] = Field([1, 2, 3, 5, 8, 13, 21, 34], description="lower edges of the gap-span bins (frames)")
    noise_edges: list[float] = Field([0.0, 10.0, 50.0, 120.0], description="lower edges of the noise-level bins (mm, "
                                     "posefix.models.calibration.noise_level)")
    min_count: PositiveInt = Field(30, description="fewest repaired joints a bin is fitted on (else its row's factor)")
    speed: bool = Field(False, description="widen the radius of fast-moving joints (an exponent fitted on the speed)")
    per_joint: bool = Field(False, description="a scale per joint (hands and feet are repaired worse than hips)")
    span_and_noise: bool = Field(False, description="the base also grows with the gap span and the noise level (powers "
                                 "fitted with the other terms), so that the error is ranked within a bin too")
    frame_share_weight: float = Field(0.0, ge=0, description="the gap span counts as span x (1 + this x the share "
                                      "of the frame's joints missing): a joint missing with its whole frame is repaired "
                                      "worse than one missing alone with the same span")
    seed: int = 0
    threads: PositiveInt | None = None


def validation_windows(model: Repairer, data: str | None, stride: int) -> tuple[np.ndarray, str]:
    found = validation_sequences(data, model.skeleton, model.config.fps, model.config.training.get("held_out", []))
    if found is None:
        raise PosefixInputError("this Repairer held no train-split file out of its training and its data set has no "
                                "validation split; an uncertainty is calibrated on motion the model has not fitted "
                                "(train it with held_out files)")
    sequences, where = found
    return windows(sequences, model.config.window, stride), where


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order]) / weights.sum()
    return float(values[order][min(np.searchsorted(cumulative, q), len(values) - 1)])


def fit_factors(ratio, span, level, weight, span_edges, noise_edges, q: float, min_count: int) -> list[list[float]]:
    """[noise bin][span bin] weighted ``q`` quantiles of ``ratio``; a bin with fewer than ``min_count`` entries takes
    the factor of the span bin below it, or of its noise row pooled (or of every entry, for an empty row)."""
    rows = np.clip(np.searchsorted(noise_edges, level, side="right") - 1, 0, len(noise_edges) - 1)
    columns = np.clip(np.searchsorted(span_edges, span, side="right") - 1, 0, len(span_edges) - 1)
    everything = weighted_quantile(ratio, weight, q)
    factors = []
    for r in range(len(noise_edges)):
        in_row = rows == r
        pooled = weighted_quantile(ratio[in_row], weight[in_row], q) if in_row.sum() >= min_count else everything
        row = []
        for c in range(len(span_edges)):
            cell = in_row & (columns == c)
            # Too few entries: the span bin below (a longer gap is never easier), else the row's pooled quantile.
            row.append(weighted_quantile(ratio[cell], weight[cell], q) if cell.sum() >= min_count else
                       row[-1] if row else pooled)
        factors.append(row)
    return factors


def fit_base(error, spread, span, level, speed, joint, weight, joints: int, *, with_speed: bool,
             per_joint: bool, span_and_noise: bool = False) -> dict:
    """The base's spread and speed exponents and joint scales (UncertaintyCalibration fields): weighted least squares
    of log(error + 0.1 mm) on log(spread + 1 mm), log(1 + speed / 100 mm/s) and the joint, with log(span + 1) and
    log(noise level + 1) beside them so that those do not lend their effect to the others (``span_and_noise``: their
    powers are kept as well). None asked for: the base stays the spread + 1 mm."""
    if not (with_speed or per_joint or span_and_noise):
        return {}
    columns = [np.ones_like(error), np.log(span + 1.0), np.log(level + 1.0), np.log(spread + SPREAD_FLOOR_MM)]
    if with_speed:
        columns.append(np.log1p(speed / SPEED_UNIT_MM_S))
    if per_joint:
        columns += [(joint == j).astype(np.float64) for j in range(1, joints)]
    design = np.stack(columns, axis=1) * np.sqrt(weight)[:, None]
    beta = np.linalg.lstsq(design, np.log(error + 0.1) * np.sqrt(weight), rcond=None)[0]
    fitted = {"spread_exponent": round(float(beta[3]), 4)}
    if span_and_noise:
        fitted["span_exponent"], fitted["noise_exponent"] = round(float(beta[1]), 4), round(float(beta[2]), 4)
    if with_speed:
        fitted["speed_exponent"] = round(float(beta[4]), 4)
    if per_joint:
        offsets = np.concatenate([[0.0], beta[-(joints - 1):]])
        fitted["joint_scales"] = [round(float(v), 4) for v in np.exp(offsets - offsets.mean())]
    return fitted


def calibrate_uncertainty(config: CalibrateUncertaintyConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    check_patterns(config.patterns)
    model = Repairer.from_pretrained(config.model)
    raw = model.with_config(uncertainty=None)
    clean, where = validation_windows(model, config.data, config.stride)
    per_pattern = {}
    bar = TrainingProgress(len(config.patterns), enabled=progress, unit=" mm", quantity="r-ADE",
                           label="repairing validation windows")
    for i, pattern in enumerate(config.patterns):
        observed, mask = corrupt_windows(clean, pattern, model.skeleton, seed=config.seed + 1000 * i)
        result, features = raw._repair(observed, mask, seed=config.seed)
        missing = ~mask
        error = joint_errors(result.positions, clean)[missing]
        joint = np.broadcast_to(np.arange(mask.shape[-1]), mask.shape)[missing]
        # error, spread, span, level, speed, missing share, joint
        per_pattern[pattern] = (error,) + tuple(f[missing] for f in features) + (joint,)
        bar.update(1, float(error.mean()) if error.size else float("nan"))
    bar.close()
    parts = [p for p in per_pattern.values() if len(p[0])]
    error, spread, span, level, speed, share, joint = (np.concatenate([p[k] for p in parts]).astype(np.float64)
                                                       for k in range(7))
    joint = joint.astype(int)
    weight = np.concatenate([np.full(len(p[0]), 1.0 / len(p[0])) for p in parts])  # every pattern counts alike
    lookup = UncertaintyCalibration(span_edges=[1], noise_edges=[0.0], factors=[[1.0]],
                                    frame_share_weight=config.frame_share_weight)
    effective = lookup.effective_span(span, share)
    fitted = fit_base(error, spread, effective, level, speed, joint, weight, mask.shape[-1], with_speed=config.speed,
                      per_joint=config.per_joint, span_and_noise=config.span_and_noise)
    base = lookup.model_copy(update=fitted).base(spread, speed, joint, effective, level)
    factors = fit_factors(error / base, effective, level, weight, config.span_edges, config.noise_edges, config.coverage,
                          config.min_count)
    calibration = UncertaintyCalibration(coverage=config.coverage, span_edges=config.span_edges,
                                         noise_edges=config.noise_edges, factors=factors,
                                         frame_share_weight=config.frame_share_weight, **fitted)
    coverage = {pattern: round(float((e <= calibration.radius(sp, sn, lv, v, j, m)).mean()), 3)
                for pattern, (e, sp, sn, lv, v, m, j) in per_pattern.items() if len(e)}
    rank = float(spearmanr(calibration.radius(spread, span, level, speed, joint, share), error)[0])
    model.config = model.config.model_copy(update={"uncertainty": calibration.model_copy(update={
        "held_out_coverage": coverage, "rank_correlation": round(rank, 3),
        "fitted_on": f"{len(clean)} windows of {model.config.window} frames (stride {config.stride}) from "
                     f"{where}, each with {len(per_pattern)} patterns "
                     f"(corruption seed {config.seed} + 1000 x pattern index), default sampler"})})
    return model.save_pretrained(Path(config.out))
