"""Fit a Repairer's gap blend on motion it was not tuned on (never the test split).

The Repairer, without the blend and before its rigid-length and end steps (what the blend reads at run time),
repairs windows of the validation motion under drawn masks: the benchmark's exact-observation patterns and
blocks that hide whole limbs for any length up to the window. For every limb, gap position and span bin
(posefix.models.gap_blend) the share of the network's departure from linear interpolation with the lowest
mean error is kept, each limb's entries joined by ``prior_entries`` entries of the bin's mean error over all
limbs (a limb seen rarely in a bin takes about the bin's share). Fitted on all but one action of CMU's train
split and scored on that one, in turn, shares by limb did as well as shares by joint (78.93 against 78.95 mm,
linear 85.92, network 81.63), and a bin for how much of the body a frame shows gained 0.1 mm, so the fit has the
fewer numbers.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, Field, PositiveInt

from posefix import skeletons
from posefix.baselines import interpolate_missing
from posefix.corrupt import corrupt
from posefix.errors import PosefixInputError
from posefix.io.dataset import dataset_of, find_root, load_split, windows
from posefix.models.gap_blend import GapBlendConfig
from posefix.models.repairer import INFERENCE_STEPS, Repairer
from posefix.skeletons import LIMBS
from posefix.train.progress import TrainingProgress
from posefix.train.windows import validation_sequences

BLEND_STEP = "gap-blend"
# The exact-observation benchmark patterns (both sides of the body for the whole-limb ones).
PATTERN_MASKS = ("random-joints-0.1", "random-joints-0.2", "random-joints-0.3", "random-joints-0.4", "leg-arm",
                 "leg-arm-mirrored", "structured-leg", "structured-leg-mirrored", "missing-frames")


class FitGapBlendConfig(BaseModel):
    model: str = Field(description="the Repairer to blend (name or folder)")
    out: str = Field(description="folder for the Repairer with its blend")
    data: str | None = None
    held_out: list[str] | None = Field(None, description="train files to fit on where the data set has no validation "
                                       "split (default: the Repairer's own held_out)")
    train_split: bool = Field(False, description="fit on the whole train split instead: for a Repairer that held "
                              "nothing out (its network has fitted these files; the record says so)")
    span_seconds: list[float] = Field([0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.4],
                                      description="upper edges of the span bins (s); longer spans share the last bin")
    stride: PositiveInt = Field(2, description="frames between the validation windows")
    draws: PositiveInt = Field(4, description="masks drawn per window")
    shares: int = Field(21, ge=2, description="shares tried, evenly spaced from 0 to 1")
    prior_entries: PositiveInt = Field(200, description="weight, in entries, of a bin's mean over all limbs in each "
                                       "limb's choice")
    seed: int = 0
    threads: int | None = None
    chunk: PositiveInt = 256


def draw_fit_mask(rng: np.random.Generator, clean: np.ndarray, skeleton: str) -> np.ndarray:
    """(T, J) observed mask: half the time a benchmark pattern, else 1-3 blocks each hiding 1-4 limbs for 1 to T frames."""
    frames, joints = clean.shape[:2]
    if rng.random() < 0.5:
        return corrupt(clean, PATTERN_MASKS[rng.integers(len(PATTERN_MASKS))], rng, skeleton).mask
    sk = skeletons.get(skeleton)
    mask = np.ones((frames, joints), bool)
    for _ in range(rng.integers(1, 4)):
        limbs = rng.choice(LIMBS, size=rng.integers(1, 5), replace=False)
        length = int(rng.integers(1, frames + 1))
        start = int(rng.integers(0, frames - length + 1))
        mask[start:start + length, sk.limbs(limbs)] = False
    if not mask.any():
        mask[rng.integers(frames)] = True
    return mask


def choose_shares(departure: np.ndarray, residual: np.ndarray, group: np.ndarray, bin_: np.ndarray, groups: int,
                  bins: int, shares: np.ndarray, prior_entries: int) -> tuple[np.ndarray, np.ndarray]:
    """Per (group, bin) the share s with the lowest mean |s * departure - residual| over its entries (departure: the
    network's repair minus the interpolation; residual: the truth minus it), its entries joined by ``prior_entries``
    entries of the bin's mean over all groups (so a group seen rarely in a bin takes about the bin's share), and the
    entries counted: (groups, bins) each."""
    key = group * bins + bin_
    counts = np.bincount(key, minlength=groups * bins).reshape(groups, bins)
    errors = np.stack([np.bincount(key, np.linalg.norm(s * departure - residual, axis=-1), minlength=groups * bins)
                       for s in shares]).reshape(len(shares), groups, bins)
    pooled = errors.sum(axis=1) / np.maximum(counts.sum(axis=0), 1)  # (shares, bins): mean error an entry
    chosen = shares[(errors + prior_entries * pooled[:, None]).argmin(axis=0)]
    return chosen, counts


def fit_gap_blend(config: FitGapBlendConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    start = time.time()
    source = Repairer.from_pretrained(config.model)
    held_out = config.held_out if config.held_out is not None else source.config.training.get("held_out", [])
    if config.train_split:
        root = find_root(config.data, source.skeleton, "train")
        found = ([seq for _, seq in load_split(root, "train", fps=source.config.fps, skeleton=source.skeleton)],
                 f"the {dataset_of(source.skeleton).title} train split (which the network trained on)")
        held_out = []
    else:
        found = validation_sequences(config.data, source.skeleton, source.config.fps, held_out)
    if found is None:
        raise PosefixInputError(f"{source.skeleton} has no validation split and {config.model} held no train file out; "
                                "name the files to fit on with held_out")
    sequences, described = found
    base = source.without(BLEND_STEP).without("end-correction")
    clean = windows(sequences, base.config.window, config.stride).astype(np.float32)
    rng = np.random.default_rng(config.seed)
    edges = np.asarray(config.span_seconds)
    joints = base.config.network.joints
    limb_of = np.array([LIMBS.index(limb) for limb in skeletons.get(base.skeleton).limb_of_joint])
    blend = GapBlendConfig(span_seconds=config.span_seconds, shares=np.ones((joints, 2, len(edges))).tolist())
    parts = {"departure": [], "residual": [], "joint": [], "bin": []}
    bar = TrainingProgress(config.draws * len(clean), enabled=progress, unit=" mm", quantity="repair error",
                           label="repairing for the gap blend")
    for _ in range(config.draws):
        for i in range(0, len(clean), config.chunk):
            truth = clean[i:i + config.chunk]
            mask = np.stack([draw_fit_mask(rng, window, base.skeleton) for window in truth])
            values = np.where(mask[..., None], truth, np.nan).astype(np.float32)
            repaired = base.repair(values, mask, seed=int(rng.integers(1 << 31)), keep_lengths=False).positions
            linear = interpolate_missing(values, mask)
            missing = ~mask
            parts["departure"].append((repaired - linear)[missing])
            parts["residual"].append((truth - linear)[missing])
            parts["joint"].append(np.nonzero(missing)[2])
            parts["bin"].append(blend.bins(mask, base.config.fps)[missing])
            bar.update(len(truth), float(np.linalg.norm(repaired - truth, axis=-1)[missing].mean()))
    bar.close()
    d, r, j, b = (np.concatenate(parts[k]) for k in ("departure", "residual", "joint", "bin"))
    grid = np.linspace(0.0, 1.0, config.shares)
    by_limb, counts = choose_shares(d, r, limb_of[j], b, len(LIMBS), blend.bin_count, grid, config.prior_entries)
    shares = by_limb[limb_of]  # (J, bins)
    blended = np.linalg.norm(shares[j, b][:, None] * d - r, axis=-1)
    record = {
        "fitted_on": f"{len(clean)} windows of {described} ({base.config.window} frames, stride {config.stride}), "
                     f"{config.draws} masks each: the exact benchmark patterns and blocks hiding 1-4 limbs",
        "held_out": list(held_out), "seed": config.seed,
        "entries_by_limb": dict(zip(LIMBS, counts.reshape(len(LIMBS), 2, len(edges)).tolist())),
        "error_mm": {"linear": round(float(np.linalg.norm(r, axis=-1).mean()), 3),
                     "network": round(float(np.linalg.norm(d - r, axis=-1).mean()), 3),
                     "blended": round(float(blended.mean()), 3),
                     "note": "missing joints of the windows fitted, before the rigid-length and end steps (in-sample)"},
        "wall_time_s": round(time.time() - start, 1), "repairer": str(config.model),
    }
    fitted = GapBlendConfig(span_seconds=config.span_seconds, shares=shares.reshape(joints, 2, len(edges)).round(3).tolist())
    inference = [step for step in INFERENCE_STEPS if step in source.config.inference or step == BLEND_STEP]
    model = source.with_config(gap_blend=fitted, inference=inference, training=dict(source.config.training, gap_blend=record))
    return model.save_pretrained(Path(config.out))
