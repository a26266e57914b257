"""Stand-ins for HRI's ``AttModel`` and PGBIG's ``MultiStageModel``, for tests and examples without the real code.

They behave like the official modules wherever a shim around them can go wrong: the same
constructor and ``forward`` argument names, the frames they read, the output layouts, a
BatchNorm over the batch (so a call in training mode on a batch of one fails exactly as the
real one does), and the device handling of the official forward (HRI builds a constant with
``.cuda()`` inside ``forward``, which fails on a machine without a GPU; PGBIG moves its
constants to ``opt.cuda_idx``). What they forecast is a plain function of the frames they read
(``continuation``), so a test can check which frames were read, in which units and how the
output was cut. They are not the real models: the examples take ``--model-code`` for those.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Callable

import torch
from torch import nn

# (history (B, T, F), frame numbers 1..n on the model's device) -> the next n frames (B, n, F).
Continuation = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def damped_velocity(history: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    """The last velocity, damped by 0.8 a frame: a plausible forecast with no weights."""
    velocity = history[:, -1:] - history[:, -2:-1]
    travelled = torch.cumsum(0.8 ** frames, 0).view(1, -1, 1)
    return history[:, -1:] + travelled * velocity


def last_plus_frame_number(history: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
    """Forecast frame n is the last frame read plus n model units on every feature."""
    return history[:, -1:] + frames.view(1, -1, 1)


def _through_batchnorm(forecast: torch.Tensor, normalised: torch.Tensor) -> torch.Tensor:
    # The BatchNorm's output joins the forecast with weight zero: it runs (and fails) as in the
    # real model without changing the known function.
    return forecast + 0.0 * normalised.mean(dim=1).view(-1, 1, 1)


class AttModelStandIn(nn.Module):
    """``AttModel(in_features, kernel_size=10, d_model, ...)``; ``forward(src, output_n=25, input_n=50, itera=1)``
    reads ``src[:, :input_n]`` and returns (B, kernel_size + output_n, itera, F), as HRI's model does."""

    def __init__(self, in_features: int = 66, kernel_size: int = 10, d_model: int = 8, num_stage: int = 12,
                 dct_n: int = 20, continuation: Continuation = damped_velocity):
        super().__init__()
        self.kernel_size, self.d_model, self.num_stage, self.dct_n = kernel_size, d_model, num_stage, dct_n
        self.convQ = nn.Sequential(nn.Conv1d(in_features, d_model, kernel_size=6, bias=False), nn.ReLU())
        self.bn = nn.BatchNorm1d(d_model)
        self.continuation = continuation
        self.seen: list[torch.Tensor] = []

    def forward(self, src, output_n=25, input_n=50, itera=1):
        src = src[:, :input_n]
        self.seen.append(src.detach().clone())
        # As in the official forward: a constant made with .cuda(), whatever device the model is on.
        frames = torch.arange(1, output_n + 1, dtype=torch.float32).cuda()
        normalised = self.bn(self.convQ(src.transpose(1, 2) / 1000.0).mean(dim=-1))
        history, outputs = src, []
        for _ in range(itera):
            future = _through_batchnorm(self.continuation(history, frames), normalised)
            outputs.append(torch.cat([history[:, -self.kernel_size:], future], dim=1).unsqueeze(2))
            history = torch.cat([history, future], dim=1)
        return torch.cat(outputs, dim=2)


def pgbig_options(in_features: int = 66, cuda_idx: str = "cpu") -> SimpleNamespace:
    """The options ``MultiStageModel(opt)`` is built from, with the official training's values."""
    return SimpleNamespace(kernel_size=10, d_model=16, dct_n=35, in_features=in_features, drop_out=0.3, input_n=10,
                           output_n=25, num_stage=12, cuda_idx=cuda_idx)


class MultiStageModelStandIn(nn.Module):
    """``MultiStageModel(opt)``; ``forward(src, input_n=10, output_n=10, itera=1)`` ignores its arguments
    (``opt`` rules), reads the first ``opt.input_n`` frames and returns four stages of
    (B, input_n + output_n, F), final first, as PGBIG's model does."""

    def __init__(self, opt: SimpleNamespace | None = None, continuation: Continuation = damped_velocity):
        super().__init__()
        self.opt = opt if opt is not None else pgbig_options()
        self.in_features, self.input_n, self.output_n = self.opt.in_features, self.opt.input_n, self.opt.output_n
        self.bn = nn.BatchNorm1d(self.in_features)
        self.continuation = continuation
        self.seen: list[torch.Tensor] = []

    def forward(self, src, input_n=10, output_n=10, itera=1):
        head = src[:, : self.input_n]
        self.seen.append(head.detach().clone())
        frames = torch.arange(1, self.output_n + 1, dtype=torch.float32).to(self.opt.cuda_idx)
        future = _through_batchnorm(self.continuation(head, frames), self.bn(head.mean(dim=1)))
        final = torch.cat([head, future], dim=1)
        # The earlier stages are worse guesses; a shim must take the final one.
        earlier = [torch.cat([head, future + 100.0 * stage * frames.view(1, -1, 1)], dim=1) for stage in (1, 2, 3)]
        return (final, *earlier)
