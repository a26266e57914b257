"""Training windows from a data set's train split, with augmentation and corruptions drawn per window."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posefix import skeletons
from posefix.baselines import first_guess
from posefix.corrupt import LIMB_OCCLUSIONS, MIRRORED_PATTERNS, PATTERNS, corrupt
from posefix.errors import PosefixInputError
from posefix.io.dataset import dataset_of, file_name, find_root, load_split, split_files, windows
from posefix.models.repairer import NOISY_CONFIDENCE, RIGID_TOLERANCE_MM
from posefix.rigid import RigidLengths, guess_on_rigid_lengths

# What training draws from: every benchmark pattern, with the random ones at varied rates.
TRAIN_PATTERNS = (
    "random-joints", "random-joints", "leg-arm", "structured-leg", "missing-frames",
    "gauss-25", "gauss-50", "estimator",
)


def occluded_limbs(patterns) -> list[str] | None:
    """The limbs a training run hides as whole-limb occlusions (None if it draws no such pattern); mirroring
    the motion before corrupting it leaves them where they are."""
    limbs = dict.fromkeys(limb for pattern in patterns for limb in LIMB_OCCLUSIONS.get(pattern, ()))
    return list(limbs) or None


def training_windows(root, *, length: int = 50, stride: int = 2, phases=(0.0, 0.2, 0.4, 0.6, 0.8),
                     fps: float = 25.0, skeleton: str = "cmu25", with_actions: bool = False, speeds=(1.0,),
                     held_out=()):
    """Windows from the train split resampled at several phase offsets: (N, length, J, 3) mm;
    with ``with_actions``, also each window's action (the file's folder name). Each of ``speeds``
    plays the motion that much faster (read at ``fps / speed``, used as ``fps``): people do the
    same movements at other paces, so the velocities a model learns to continue vary more.
    Files named in ``held_out`` (e.g. ``walking/walking_5``) are left out, to validate on motion
    the model has not fitted; a name the train split does not have is refused."""
    known = {file_name(f) for f in split_files(Path(root), "train", skeleton)}
    unknown = sorted(set(held_out) - known)
    if unknown:
        raise PosefixInputError(f"held-out file(s) {unknown} are not in the train split; names look like "
                                f"{sorted(known)[0]!r} (action folder / file name without extension)")
    out, actions = [], []
    for speed in speeds:
        for phase in phases:
            for name, seq in load_split(root, "train", fps=fps / speed, skeleton=skeleton, phase=phase):
                if seq.num_frames >= length and name not in held_out:
                    out.append(windows([seq], length, stride))
                    actions += [name.split("/")[0]] * len(out[-1])
    if not out:
        raise PosefixInputError(f"no train sequence is long enough for a window of {length} frames")
    stacked = np.concatenate(out)
    return (stacked, np.array(actions)) if with_actions else stacked


def validation_sequences(data, skeleton: str, fps: float, held_out=()) -> tuple[list, str] | None:
    """Motion a model never trained on, to choose its settings on (never the test split): the data set's validation
    split where it has one (Human3.6M: S11), else the train-split files the model held out; None if neither."""
    dataset = dataset_of(skeleton)
    if dataset.validation:
        root = find_root(data, skeleton, dataset.validation)
        sequences = [seq for _, seq in load_split(root, dataset.validation, fps=fps, skeleton=skeleton)]
        return sequences, f"the {dataset.title} {dataset.validation} split"
    if held_out:
        root = find_root(data, skeleton, "train")
        sequences = [seq for name, seq in load_split(root, "train", fps=fps, skeleton=skeleton) if name in held_out]
        return sequences, f"the {len(held_out)} train-split files held out of training"
    return None


def balanced_weights(actions: np.ndarray) -> np.ndarray:
    """Sampling probabilities that make every action equally likely (rare, fast actions such as
    jumping would otherwise be a few percent of the batches)."""
    names, index, counts = np.unique(actions, return_inverse=True, return_counts=True)
    weights = 1.0 / (len(names) * counts[index])
    return weights / weights.sum()


def augment(batch: np.ndarray, rng: np.random.Generator, skeleton: str, mirror: bool = True, max_rotation_deg: float = 0.0) -> np.ndarray:
    """Left/right mirroring (x negated, sides swapped) and rotation about the vertical axis."""
    out = batch.copy()
    if mirror:
        flip = rng.random(len(out)) < 0.5
        out[flip] = skeletons.get(skeleton).mirror(out[flip])
    if max_rotation_deg > 0:
        angle = np.deg2rad(rng.uniform(-max_rotation_deg, max_rotation_deg, len(out)))
        c, s = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
        x, z = out[..., 0].copy(), out[..., 2].copy()
        out[..., 0], out[..., 2] = c * x + s * z, -s * x + c * z
    return out


def check_train_patterns(patterns) -> tuple[str, ...]:
    """The patterns a training run may draw from: benchmark names, or ``random-joints`` (a rate drawn per window)."""
    allowed = set(PATTERNS) | set(MIRRORED_PATTERNS) | {"random-joints"}
    unknown = [p for p in patterns if p not in allowed]
    choices = f"choose from random-joints, {', '.join(PATTERNS + MIRRORED_PATTERNS)} (repeat a name to draw it more often)"
    if not patterns:
        raise ValueError(f"no training corruption given; {choices}")
    if unknown:
        raise ValueError(f"unknown training corruption {', '.join(map(repr, unknown))}; {choices}")
    return tuple(patterns)


def draw_corruption(clean: np.ndarray, rng: np.random.Generator, skeleton: str, patterns=TRAIN_PATTERNS):
    pattern = patterns[rng.integers(len(patterns))]
    if pattern == "random-joints":
        pattern = f"random-joints-{rng.uniform(0.05, 0.7):.3f}"
    return corrupt(clean, pattern, rng, skeleton)


@dataclass
class RepairBatch:
    clean: np.ndarray  # (B, T, J, 3)
    observed: np.ndarray  # (B, T, J, 3), NaN where missing
    mask: np.ndarray  # (B, T, J)
    guess: np.ndarray  # (B, T, J, 3) the first guess (posefix.baselines.first_guess)
    confidence: np.ndarray  # (B, T, J): 1 on clean observed joints, NOISY_CONFIDENCE on noisy ones, 0 on missing


def repair_batch(clean: np.ndarray, rng: np.random.Generator, skeleton: str, future_frames: int = 0,
                 future_decay: float | None = None, edge_decay: float | None = None,
                 rigid: RigidLengths | None = None, patterns=TRAIN_PATTERNS) -> RepairBatch:
    """Corrupt each window with a pattern drawn from ``patterns`` (repeats weigh a pattern more); the last ``future_frames``
    frames are always missing (a block that forecasts them, as TCD's short-term block does), their
    first guess a damped-velocity continuation when ``future_decay`` is given (``edge_decay``: the same
    for the gaps at the window's ends; posefix.baselines.first_guess). With ``rigid``, the guess of the missing
    joints of windows without noise is moved onto the rigid lengths (posefix.rigid.guess_on_rigid_lengths)."""
    corrupted = [draw_corruption(window, rng, skeleton, patterns) for window in clean]
    observed = np.stack([c.positions for c in corrupted])
    mask = np.stack([c.mask for c in corrupted])
    if future_frames:
        mask[:, -future_frames:] = False
        observed[:, -future_frames:] = np.nan
    # A window with nothing observed teaches nothing; observe one frame of it.
    empty = ~mask.any(axis=(1, 2))
    if empty.any():
        mask[empty, 0] = True
        observed[empty, 0] = clean[empty, 0]
    guess = first_guess(observed, mask, edge_decay=edge_decay, future_frames=future_frames, future_decay=future_decay)
    noisy = np.array([c.noisy for c in corrupted])
    if rigid is not None:
        guess = guess_on_rigid_lengths(guess, observed, mask, rigid, RIGID_TOLERANCE_MM, leave=noisy)
    confidence = mask * np.where(noisy, NOISY_CONFIDENCE, 1.0)[:, None, None]
    return RepairBatch(clean=clean, observed=observed, mask=mask, guess=guess, confidence=confidence.astype(np.float32))
