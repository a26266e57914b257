"""Fit a Repairer's end correction (posefix.models.end_correction) on its own repairs of train-split windows.

The Repairer repairs corrupted training windows as ``Repairer.repair`` does by default (its sampler, the
rigid lengths), without any correction; a ridge regression then maps each repair's end to its error at
the missing joints of its last frames.
Only patterns with exact observations are drawn: a window with noisy observations keeps its repair.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, Field, field_validator

from posefix.corrupt import NOISY_PATTERNS
from posefix.errors import PosefixInputError
from posefix.io.dataset import find_root
from posefix.metrics import joint_errors
from posefix.models.end_correction import EndCorrectionConfig, fit_end_correction
from posefix.models.repairer import Repairer
from posefix.train.progress import TrainingProgress
from posefix.train.windows import TRAIN_PATTERNS, augment, check_train_patterns, draw_corruption, training_windows


class FitEndCorrectionConfig(BaseModel):
    repairer: str = Field("cmu25", description="the Repairer to correct (name or folder)")
    out: str = Field(description="folder for the Repairer with its correction")
    data: str | None = None
    correction: EndCorrectionConfig = EndCorrectionConfig()
    patterns: list[str] | None = Field(None, description="corruptions drawn per window (default: the exact-observation "
                                       "patterns of the Repairer's training mix, with its repeats)")
    stride: int = 2
    phases: list[float] = [0.0, 0.33, 0.67]
    speeds: list[float] = [0.8, 1.0, 1.25]
    held_out: list[str] | None = Field(None, description="train files left out (default: the Repairer's own held_out)")
    seed: int = 0
    threads: int | None = None
    chunk: int = 256

    @field_validator("patterns")
    @classmethod
    def _exact_only(cls, patterns: list[str] | None) -> list[str] | None:
        if patterns is None:
            return None
        noisy = [p for p in check_train_patterns(patterns) if p in NOISY_PATTERNS]
        if noisy:
            raise ValueError(f"{', '.join(map(repr, noisy))}: not a pattern with exact observations; leave out "
                             f"{', '.join(NOISY_PATTERNS)} (the correction is for exact input only)")
        return patterns


def exact_patterns(training_patterns) -> list[str]:
    """The exact-observation patterns of a training mix, with their repeats."""
    return [p for p in training_patterns if p not in NOISY_PATTERNS]


def repair_for_fit(repairer: Repairer, clean: np.ndarray, patterns, rng: np.random.Generator):
    """Corrupt each window (N, W, J, 3) with a drawn pattern and repair it with the default sampler (a Repairer
    without an end correction): (repair, mask)."""
    corrupted = [draw_corruption(window, rng, repairer.skeleton, patterns) for window in clean]
    observed = np.stack([c.positions for c in corrupted]).astype(np.float32)
    mask = np.stack([c.mask for c in corrupted])
    empty = ~mask.any(axis=(1, 2))
    mask[empty, -1] = True  # nothing seen teaches nothing: see the last frame
    observed[empty, -1] = clean[empty, -1]
    return repairer.repair(observed, mask, seed=int(rng.integers(1 << 31))).positions, mask


def fit_repairer_end_correction(config: FitEndCorrectionConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    source = Repairer.from_pretrained(config.repairer)
    base = Repairer(source.config.model_copy(update={"end_correction": None}), source.network)
    if base.config.future_frames:
        raise PosefixInputError(f"{config.repairer} forecasts a block of {base.config.future_frames} frames; "
                                "an end correction is for Repairers whose windows end at the last observation")
    held_out = config.held_out if config.held_out is not None else base.config.training.get("held_out", [])
    patterns = config.patterns or exact_patterns(base.config.training.get("patterns", TRAIN_PATTERNS))
    rng = np.random.default_rng(config.seed)
    clean = training_windows(find_root(config.data, base.skeleton, "train"), length=base.config.window, stride=config.stride,
                             phases=config.phases, speeds=config.speeds, held_out=held_out, skeleton=base.skeleton)
    clean = augment(clean, rng, base.skeleton, mirror=True)
    start = time.time()
    bar = TrainingProgress(len(clean), enabled=progress, unit=" mm", quantity="last-frame error", label="repairing for the end correction")
    repaired, masks = [], []
    for i in range(0, len(clean), config.chunk):
        repair, mask = repair_for_fit(base, clean[i:i + config.chunk], patterns, rng)
        repaired.append(repair)
        masks.append(mask)
        bar.update(len(repair), float(joint_errors(repair[:, -1], clean[i:i + len(repair), -1])[~mask[:, -1]].mean()))
    bar.close()
    repaired, mask = np.concatenate(repaired), np.concatenate(masks)
    correction = fit_end_correction(repaired, clean, mask, config.correction)
    after = repaired.copy()
    after[:, -config.correction.frames:] += correction(repaired, mask)
    missing = ~mask[:, -1]
    before_mm = float(joint_errors(repaired[:, -1], clean[:, -1])[missing].mean())
    after_mm = float(joint_errors(after[:, -1], clean[:, -1])[missing].mean())
    record = {
        "fitted_on": f"{len(clean)} train-split windows ({base.config.window} frames, stride {config.stride}, phases "
                     f"{config.phases}, speeds {config.speeds}, mirrored), one drawn corruption each",
        "patterns": list(patterns), "held_out": list(held_out), "seed": config.seed,
        "last_frame_error_mm": {"before": round(before_mm, 3), "after": round(after_mm, 3),
                                "note": "missing joints of the last frame, on the windows fitted (in-sample)"},
        "wall_time_s": round(time.time() - start, 1), "repairer": str(config.repairer),
    }
    training = dict(base.config.training, end_correction=record)
    model = Repairer(base.config.model_copy(update={"end_correction": config.correction, "training": training}), base.network)
    with torch.no_grad():
        model.end_correction.load_state_dict(correction.state_dict())
    return model.save_pretrained(Path(config.out))
