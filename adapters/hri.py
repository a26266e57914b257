"""A shim that makes a user's frozen HRI ("History Repeats Itself", Mao et al. 2020) model a Predictor."""

from __future__ import annotations

import math

import torch

from posefix.adapters.frozen import FrozenModuleAdapter, frozen


class HRIAdapter(FrozenModuleAdapter):
    """Wrap an ``AttModel`` built from the user's own copy of the HRI code.

    The model reads exactly the last ``input_n`` = 50 observed frames. Each of its
    iterations forecasts ``output_n`` frames (10, as the official evaluation does)
    and appends them to its own history, so a horizon of H frames runs
    ``ceil(H / output_n)`` autoregressive iterations in one call; rows ``[:, 10:]``
    of every iteration are put in time order and cut to H.
    """

    name = "hri"

    def __init__(self, model: torch.nn.Module, skeleton: str = "h36m22", *, input_n: int = 50, output_n: int = 10,
                 mm_per_unit: float | None = None, fps: float | None = None):
        super().__init__(model, skeleton, in_features=_in_features(model), mm_per_unit=mm_per_unit, fps=fps)
        self.observed_frames = input_n
        self.input_n, self.output_n = input_n, output_n
        self.kernel_size = int(getattr(model, "kernel_size", 10))

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        src = self.to_model(observed[:, -self.input_n:])
        itera = max(1, math.ceil(horizon / self.output_n))
        with frozen(self.model):
            out = self.model(src, output_n=self.output_n, input_n=self.input_n, itera=itera)
        # (B, kernel_size + output_n, itera, F): drop the 10 reconstructed rows, then iteration-major time order.
        future = out[:, self.kernel_size:].transpose(1, 2).reshape(out.shape[0], itera * self.output_n, -1)
        return self.from_model(future[:, :horizon], observed)


def _in_features(model: torch.nn.Module) -> int | None:
    """AttModel keeps no in_features attribute; its query convolution's input channels are the features."""
    conv_q = getattr(model, "convQ", None)
    if isinstance(conv_q, torch.nn.Sequential) and len(conv_q) and hasattr(conv_q[0], "in_channels"):
        return conv_q[0].in_channels
    return getattr(model, "in_features", None)
