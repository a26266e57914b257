"""What the Repairer and the Refiner share: the settings of a conditional diffusion model over a
window of frames, and the network as an estimator of the clean (scaled) correction.

The network reads, per frame and joint, the noisy correction ``x_t``, the
first guess (normalised by the training pose statistics), the mask and the
confidence, and predicts v; the clean estimate is ``a * x_t - s * v``.
"""

from __future__ import annotations

import torch
from pydantic import BaseModel, ConfigDict, Field

from posefix.diffusion import CosineSchedule
from posefix.models.base import FORMAT_VERSION



class DiffusionModelConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")  # a misspelt setting is an error, not a silent default

    format_version: int = FORMAT_VERSION
    skeleton: str = "cmu25"
    fps: float = Field(25.0, gt=0)
    diffusion_steps: int = Field(50, ge=1)
    schedule_offset: float = 0.008
    max_beta: float = 0.5
    default_steps: int = Field(5, ge=1)
    default_samples: int = Field(5, ge=1)
    weights_sha256: str | None = None
    training: dict = Field(default_factory=dict, description="how the weights were made")


class ConditionalDenoiser:
    """Mixed into a model that has ``network``, ``config`` (a DiffusionModelConfig with a
    ``normalisation`` holding ``mean_pose`` and ``position_scale``)."""

    def _setup_diffusion(self) -> None:
        config = self.config
        self.schedule = CosineSchedule(config.diffusion_steps, config.schedule_offset, config.max_beta)
        self._mean_pose = torch.tensor(config.normalisation.mean_pose, dtype=torch.float32)
        self._position_scale = float(config.normalisation.position_scale)

    def network_inputs(self, x_t, guess, mask, confidence) -> torch.Tensor:
        guess_n = (guess - self._mean_pose.to(guess.device)) / self._position_scale
        return torch.cat([x_t, guess_n, mask[..., None], confidence[..., None]], dim=-1)

    def predict_clean(self, x_t, t, guess, mask, confidence, network=None) -> torch.Tensor:
        """The clean correction estimate; ``network`` (default: the model's) lets training pass its DDP wrapper."""
        network = self.network if network is None else network
        v = network(self.network_inputs(x_t, guess, mask, confidence), t)
        a, s = self.schedule.signal_and_noise(t)
        return a.view(-1, 1, 1, 1) * x_t - s.view(-1, 1, 1, 1) * v
