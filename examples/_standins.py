"""Stand-ins for HRI's AttModel and PGBIG's MultiStageModel, used by the examples when the real code is absent.

They honour the published forward() contracts (arguments, which frames they read, output layout) and
forecast a damped continuation of the last observed velocity. They are not the real models; pass
--model-code and --checkpoint to the examples to run those.
"""

from types import SimpleNamespace

import torch
from torch import nn


def _damped(history: torch.Tensor, frames: int) -> torch.Tensor:
    velocity = history[:, -1:] - history[:, -2:-1]
    steps = torch.cumsum(0.8 ** torch.arange(1, frames + 1, dtype=history.dtype), 0).view(1, -1, 1)
    return history[:, -1:] + steps * velocity


class AttModelStandIn(nn.Module):
    """forward(src, output_n=25, input_n=50, itera=1) -> (B, 10 + output_n, itera, F), as HRI's AttModel."""

    def __init__(self, in_features=75, kernel_size=10):
        super().__init__()
        self.kernel_size = kernel_size
        self.convQ = nn.Sequential(nn.Conv1d(in_features, 8, kernel_size=6), nn.ReLU())

    def forward(self, src, output_n=25, input_n=50, itera=1):
        history, outputs = src[:, :input_n], []
        for _ in range(itera):
            future = _damped(history, output_n)
            outputs.append(torch.cat([history[:, -self.kernel_size:], future], dim=1).unsqueeze(2))
            history = torch.cat([history, future], dim=1)
        return torch.cat(outputs, dim=2)


class MultiStageModelStandIn(nn.Module):
    """forward(src, ...) reads the first 10 frames and returns 4 stages of (B, 35, F), as PGBIG's model."""

    def __init__(self, in_features=75):
        super().__init__()
        self.opt = SimpleNamespace(in_features=in_features, input_n=10, output_n=25, kernel_size=10, cuda_idx="cpu")
        self.in_features, self.input_n, self.output_n = in_features, 10, 25
        self.bn = nn.BatchNorm1d(in_features)

    def forward(self, src, input_n=10, output_n=10, itera=1):
        head = src[:, : self.input_n]
        final = torch.cat([head, _damped(head, self.output_n)], dim=1)
        return final, final, final, final
