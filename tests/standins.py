"""Small modules that honour the HRI and PGBIG contracts (THIRD_PARTY.md) and compute a known function.

Forecast frame n (1-based, chronological) is the last frame read plus n model units on every
feature, so a test can tell which frames were read, in which units, and how the output was cut.
Both contain BatchNorm and refuse to run in training mode, as a frozen model must be run.
"""

from types import SimpleNamespace

import torch
from torch import nn


class StandInHRI(nn.Module):
    def __init__(self, in_features=66, kernel_size=10):
        super().__init__()
        self.kernel_size = kernel_size
        self.convQ = nn.Sequential(nn.Conv1d(in_features, 4, kernel_size=6), nn.ReLU())
        self.bn = nn.BatchNorm1d(4)
        self.seen = []

    def forward(self, src, output_n=25, input_n=50, itera=1):
        assert not self.training, "run a frozen model in eval mode"
        assert src.device == self.convQ[0].weight.device
        src = src[:, :input_n]
        self.seen.append(src.clone())
        outputs, history = [], src
        for _ in range(itera):
            last = history[:, -1:]
            future = last + torch.arange(1, output_n + 1, dtype=src.dtype).view(1, -1, 1)
            rows = torch.cat([history[:, -self.kernel_size:], future], dim=1)
            outputs.append(rows.unsqueeze(2))
            history = torch.cat([history, future], dim=1)
        return torch.cat(outputs, dim=2)  # (B, kernel_size + output_n, itera, F)


class StandInPGBIG(nn.Module):
    def __init__(self, in_features=66):
        super().__init__()
        self.opt = SimpleNamespace(kernel_size=10, d_model=16, dct_n=35, in_features=in_features, input_n=10,
                                   output_n=25, num_stage=12, cuda_idx="cpu")
        self.in_features, self.input_n, self.output_n = in_features, 10, 25
        self.bn = nn.BatchNorm1d(in_features)
        self.seen = []

    def forward(self, src, input_n=10, output_n=10, itera=1):
        assert not self.training, "run a frozen model in eval mode"
        head = src[:, : self.input_n]  # reads the FIRST input_n frames, ignores its arguments
        self.seen.append(head.clone())
        last = head[:, -1:]
        steps = torch.arange(1, self.output_n + 1, dtype=src.dtype).view(1, -1, 1)
        final = torch.cat([head, last + steps], dim=1)
        others = [torch.cat([head, last + 100 * steps], dim=1) for _ in range(3)]
        return (final, *others)
