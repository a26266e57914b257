"""A shim that makes a user's frozen HRI ("History Repeats Itself", Mao et al. 2020) model a Predictor."""

from __future__ import annotations

import math

import torch

from posefix.adapters.frozen import FrozenModuleAdapter


def hri_forecast(out: torch.Tensor, kernel_size: int = 10) -> torch.Tensor:
    """HRI's output (B, kernel_size + output_n, itera, F) -> its forecast (B, itera * output_n, F) in time order.

    Rows ``[:, :kernel_size]`` reconstruct the last observed frames; each iteration's rows after
    them are the next ``output_n`` frames.
    """
    rows = out[:, kernel_size:]
    return rows.transpose(1, 2).reshape(out.shape[0], rows.shape[2] * rows.shape[1], out.shape[3])


def hri_with_forecast(out: torch.Tensor, forecast: torch.Tensor, kernel_size: int = 10) -> torch.Tensor:
    """The inverse of ``hri_forecast``: a copy of ``out`` whose forecast rows are ``forecast`` (B, itera * output_n, F)."""
    b, rows, itera, features = out.shape
    result = out.clone()
    result[:, kernel_size:] = forecast.reshape(b, itera, rows - kernel_size, features).transpose(1, 2).to(out)
    return result


class HRIAdapter(FrozenModuleAdapter):
    """Wrap an ``AttModel`` built from the user's own copy of the HRI code.

    The model reads exactly the last ``input_n`` = 50 observed frames. Each of its
    iterations forecasts ``output_n`` frames (10, as the official evaluation does)
    and appends them to its own history, so a horizon of H frames runs
    ``ceil(H / output_n)`` autoregressive iterations in one call; rows ``[:, 10:]``
    of every iteration are put in time order and cut to H. The official forward builds
    its DCT matrices with ``.cuda()``; with ``map_cuda`` (the default) those land on the
    model's own device, so the unmodified code runs on a CPU.
    """

    name = "hri"

    def __init__(self, model: torch.nn.Module, skeleton: str = "h36m22", *, input_n: int = 50, output_n: int = 10,
                 mm_per_unit: float | None = None, fps: float | None = None, map_cuda: bool = True):
        super().__init__(model, skeleton, in_features=_in_features(model), mm_per_unit=mm_per_unit, fps=fps,
                         map_cuda=map_cuda)
        self.observed_frames = input_n
        self.input_n, self.output_n = input_n, output_n
        self.kernel_size = int(getattr(model, "kernel_size", 10))

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        src = self.to_model(observed[:, -self.input_n:])
        itera = max(1, math.ceil(horizon / self.output_n))
        out = self.call_model(src, output_n=self.output_n, input_n=self.input_n, itera=itera)
        return self.from_model(hri_forecast(out, self.kernel_size)[:, :horizon], observed)


def _in_features(model: torch.nn.Module) -> int | None:
    """AttModel keeps no in_features attribute; its query convolution's input channels are the features."""
    conv_q = getattr(model, "convQ", None)
    if isinstance(conv_q, torch.nn.Sequential) and len(conv_q) and hasattr(conv_q[0], "in_channels"):
        return conv_q[0].in_channels
    return getattr(model, "in_features", None)
