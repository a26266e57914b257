"""A linear correction of the last frames of each repaired window, fitted in closed form.

At a window's end the Repairer continues the motion of the joints it cannot see, and a forecaster
reading the repair carries that end forward. The network's errors there are not all noise: a ridge
regression on the repair's last ``context`` frames (every joint, relative to the last frame) predicts
part of them. The correction is fitted on the Repairer's own repairs of train-split windows with
exact observations (as ``Repairer.repair`` returns them: default sampler, rigid lengths) and applied
to the missing joints of the last ``frames`` frames of such repairs. Applied before the rigid-length
step instead, and so moved by it, it did not help.
"""

from __future__ import annotations

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

# Features are positions relative to the last frame in units of this (mm); the ridge strength refers to it.
FEATURE_SCALE_MM = 50.0


class EndCorrectionConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    context: int = Field(5, ge=2, description="last frames of a repair the correction reads")
    frames: int = Field(2, ge=1, description="last frames of a repair whose missing joints it corrects")
    ridge: float = Field(10.0, gt=0, description="ridge strength of the closed-form fit (features in units of 50 mm)")
    max_gap: int = Field(9, ge=1, description="only joints hidden for at most this many frames at the window's end are "
                         "corrected")


class EndCorrection(torch.nn.Module):
    """Maps repairs (N, T, J, 3) mm and their masks (N, T, J) to a correction (N, frames, J, 3) of the missing
    joints of their last frames (zero elsewhere)."""

    def __init__(self, config: EndCorrectionConfig, joints: int):
        super().__init__()
        self.config = config
        self.linear = torch.nn.Linear(config.context * joints * 3, config.frames * joints * 3)
        torch.nn.init.zeros_(self.linear.weight)
        torch.nn.init.zeros_(self.linear.bias)

    def features(self, repaired: np.ndarray) -> np.ndarray:
        end = repaired[:, -self.config.context:]
        return ((end - end[:, -1:]) / FEATURE_SCALE_MM).reshape(len(repaired), -1)

    def corrected(self, mask: np.ndarray) -> np.ndarray:
        """(N, frames, J) True where a joint is missing in one of the last frames and seen in one of the
        last ``max_gap + 1`` frames."""
        seen_lately = mask[:, -(self.config.max_gap + 1):].any(axis=1)
        return ~mask[:, -self.config.frames:] & seen_lately[:, None]

    @torch.inference_mode()
    def forward(self, repaired: np.ndarray, mask: np.ndarray) -> np.ndarray:
        frames = self.config.frames
        x = torch.from_numpy(self.features(repaired).astype(np.float32))
        correction = self.linear(x).numpy().reshape((len(repaired), frames) + repaired.shape[2:])
        return correction * self.corrected(mask)[..., None]


def fit_end_correction(repaired: np.ndarray, clean: np.ndarray, mask: np.ndarray,
                       config: EndCorrectionConfig) -> EndCorrection:
    """Ridge regression of the repair's error at the missing joints of the last frames on its end.

    ``repaired``, ``clean`` (N, W, J, 3) mm and ``mask`` (N, W, J), True where observed: training windows,
    their repair (``Repairer.repair`` with its defaults, no correction) and the truth. One regression serves
    every window, the error of a joint it does not correct counting as zero (an observed joint is kept
    exactly), so a joint whose end reads like an observed one is corrected less. Fitted on the missing joints
    alone, each joint its own regression, the correction was worse on held-out files."""
    if not (repaired.shape == clean.shape and repaired.shape[:3] == mask.shape):
        raise ValueError(f"repaired {repaired.shape}, clean {clean.shape} and mask {mask.shape} do not match")
    joints, frames = repaired.shape[2], config.frames
    model = EndCorrection(config, joints)
    x = model.features(repaired).astype(np.float64)
    x = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    corrected = model.corrected(mask)[..., None]
    y = ((clean[:, -frames:] - repaired[:, -frames:]) * corrected).reshape(len(x), -1).astype(np.float64)
    weights = np.linalg.solve(x.T @ x + config.ridge * np.eye(x.shape[1]), x.T @ y)
    with torch.no_grad():
        model.linear.weight.copy_(torch.from_numpy(weights[:-1].T.astype(np.float32)))
        model.linear.bias.copy_(torch.from_numpy(weights[-1].astype(np.float32)))
    return model
