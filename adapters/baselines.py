"""The forecasting baselines every table carries."""

from __future__ import annotations

import torch

from posefix import skeletons
from posefix.validate import check_fps


class ZeroVelocity:
    """Repeat the last observed pose for every future frame."""

    name = "zero-velocity"
    observed_frames = 1

    def __init__(self, skeleton: str = "cmu25", fps: float = 25.0):
        skeletons.get(skeleton)
        self.skeleton, self.fps = skeleton, check_fps(fps)

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        return observed[:, -1:].expand(-1, horizon, -1, -1).clone()


class ConstantVelocity:
    """Continue the velocity of the last two observed frames."""

    name = "constant-velocity"
    observed_frames = 2

    def __init__(self, skeleton: str = "cmu25", fps: float = 25.0):
        skeletons.get(skeleton)
        self.skeleton, self.fps = skeleton, check_fps(fps)

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        last, velocity = observed[:, -1:], observed[:, -1:] - observed[:, -2:-1]
        steps = torch.arange(1, horizon + 1, dtype=observed.dtype, device=observed.device).view(1, -1, 1, 1)
        return last + steps * velocity
