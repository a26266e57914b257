"""Shared by the examples: the bundled sample, cut into observed/future and occluded."""

import numpy as np

import posefix
from posefix.corrupt import corrupt
from posefix.demo import sample_path


def occluded_sample(pattern: str = "leg-arm", observed_frames: int = 50, seed: int = 0):
    """(clean observed, occluded observed with NaN, mask, future) from the bundled CMU walking sample."""
    sequence = posefix.load(sample_path())
    observed, future = sequence.positions[:observed_frames], sequence.positions[observed_frames:]
    occluded = corrupt(observed, pattern, seed, sequence.skeleton)
    return observed, occluded.positions, occluded.mask, future


def mpjpe_1s(forecast: np.ndarray, future: np.ndarray) -> float:
    return float(np.linalg.norm(forecast[:25] - future[:25], axis=-1).mean(axis=-1)[-1])
