"""The cosine noise schedule (Nichol & Dhariwal 2021) over a fixed number of steps."""

from __future__ import annotations

import math

import torch


class CosineSchedule:
    """``alpha_bar(t) = cos^2(((t/T + c) / (1 + c)) * pi/2)``, betas clipped at ``max_beta``.

    Step indices run 0..T-1; index t has noise level ``sqrt(1 - alpha_bar[t])``.
    """

    def __init__(self, num_steps: int = 50, offset: float = 0.008, max_beta: float = 0.5):
        if num_steps < 1:
            raise ValueError(f"num_steps must be at least 1, got {num_steps}")
        self.num_steps = num_steps
        self.offset = offset
        self.max_beta = max_beta

        def f(t: float) -> float:
            return math.cos((t / num_steps + offset) / (1 + offset) * math.pi / 2) ** 2

        betas = [min(1 - f(t + 1) / f(t), max_beta) for t in range(num_steps)]
        self.betas = torch.tensor(betas, dtype=torch.float64)
        self.alpha_bar = torch.cumprod(1 - self.betas, dim=0)
        alpha_bar = self.alpha_bar.float()
        self._signal, self._noise = alpha_bar.sqrt(), (1 - alpha_bar).sqrt()

    def signal_and_noise(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(sqrt(alpha_bar), sqrt(1 - alpha_bar)) at integer steps ``t``, float32."""
        if t.device != self._signal.device:
            self._signal, self._noise = self._signal.to(t.device), self._noise.to(t.device)
        return self._signal[t], self._noise[t]

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a, s = self.signal_and_noise(t)
        shape = (-1,) + (1,) * (x0.ndim - 1)
        return a.view(shape) * x0 + s.view(shape) * noise
