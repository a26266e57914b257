"""Samplers: they drive any denoiser that maps (x_t, t) to a clean estimate x0.

Each sampler only needs the schedule and a callable, so one trained network
serves every sampler and step count. ``start`` (default: the noisiest step)
lets the reverse process begin part-way, from a noised input rather than pure
noise: the Refiner starts from an external forecast that way.
"""

from __future__ import annotations

from typing import Callable

import torch

from posefix.diffusion.schedule import CosineSchedule

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # (x_t, t) -> x0 estimate


def _batch_t(step: int, like: torch.Tensor) -> torch.Tensor:
    return torch.full((like.shape[0],), step, dtype=torch.long, device=like.device)


class DDPMSampler:
    """The ancestral sampler of DDPM over every step of the schedule (the paper's sampler)."""

    name = "ddpm"

    def __init__(self, schedule: CosineSchedule, start: int | None = None):
        self.schedule = schedule
        self.start = _check_start(schedule, start)

    def sample(self, denoise: Denoiser, noise: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        alpha_bar = self.schedule.alpha_bar.float()
        betas = self.schedule.betas.float()
        x = noise
        for step in reversed(range(self.start + 1)):
            x0 = denoise(x, _batch_t(step, x))
            ab = alpha_bar[step]
            ab_prev = alpha_bar[step - 1] if step > 0 else torch.tensor(1.0)
            # Posterior q(x_{t-1} | x_t, x0) mean and variance.
            coef_x0 = ab_prev.sqrt() * betas[step] / (1 - ab)
            coef_xt = (1 - betas[step]).sqrt() * (1 - ab_prev) / (1 - ab)
            x = coef_x0 * x0 + coef_xt * x
            if step > 0:
                variance = betas[step] * (1 - ab_prev) / (1 - ab)
                x = x + variance.sqrt() * torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        return x


class DDIMSampler:
    """DDIM (Song et al. 2021) on an evenly spaced subset of ``steps`` of the schedule; eta = 0 is deterministic."""

    name = "ddim"

    def __init__(self, schedule: CosineSchedule, steps: int = 5, eta: float = 0.0, start: int | None = None):
        if not 1 <= steps <= schedule.num_steps:
            raise ValueError(f"steps must be between 1 and {schedule.num_steps}, got {steps}")
        self.schedule = schedule
        self.start = _check_start(schedule, start)
        self.steps = min(steps, self.start + 1)
        self.eta = eta

    def timesteps(self) -> list[int]:
        """Evenly spaced steps from ``start`` (by default the noisiest, T-1) down to 0."""
        last = self.start
        if self.steps == 1:
            return [last]
        return [round(last - i * last / (self.steps - 1)) for i in range(self.steps)]

    def sample(self, denoise: Denoiser, noise: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        alpha_bar = self.schedule.alpha_bar.float()
        x = noise
        steps = self.timesteps()
        for i, step in enumerate(steps):
            x0 = denoise(x, _batch_t(step, x))
            if i == len(steps) - 1:
                return x0
            ab, ab_prev = alpha_bar[step], alpha_bar[steps[i + 1]]
            eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
            sigma = self.eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)).sqrt()
            x = ab_prev.sqrt() * x0 + (1 - ab_prev - sigma**2).clamp(min=0).sqrt() * eps
            if self.eta > 0:
                x = x + sigma * torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
        return x


def _check_start(schedule: CosineSchedule, start: int | None) -> int:
    if start is None:
        return schedule.num_steps - 1
    if not 0 <= start < schedule.num_steps:
        raise ValueError(f"start must be between 0 and {schedule.num_steps - 1}, got {start}")
    return int(start)


def make_sampler(schedule: CosineSchedule, steps: int | None, start: int | None = None) -> DDPMSampler | DDIMSampler:
    """``steps`` None or equal to the schedule's length: DDPM; fewer: DDIM. Both begin at ``start``."""
    if steps is None or steps == schedule.num_steps:
        return DDPMSampler(schedule, start)
    return DDIMSampler(schedule, steps, start=start)
