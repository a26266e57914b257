"""A shim that makes a user's frozen PGBIG (Ma et al. 2022) model a Predictor."""

from __future__ import annotations

import torch

from posefix.adapters.frozen import FrozenModuleAdapter


def pgbig_forecast(out, input_n: int = 10, output_n: int = 25) -> torch.Tensor:
    """PGBIG's output (a tuple of 4 stages of (B, input_n + output_n, F), final first) -> its forecast (B, output_n, F)."""
    final = out[0] if isinstance(out, (tuple, list)) else out
    return final[:, input_n:input_n + output_n]


class PGBIGAdapter(FrozenModuleAdapter):
    """Wrap a ``MultiStageModel`` built from the user's own copy of the PGBIG code.

    The model reads the first ``input_n`` frames of what it is given, so the shim
    passes exactly the last ``input_n`` (10) observed frames. It returns four
    stages, final first; the forecast is ``out[0][:, input_n:input_n + output_n]``.
    Horizons beyond ``output_n`` (25) are autoregressive: the last ``input_n``
    frames of observation + forecast are fed back for another pass.
    """

    name = "pgbig"

    def __init__(self, model: torch.nn.Module, skeleton: str = "h36m22", *, mm_per_unit: float | None = None,
                 fps: float | None = None, map_cuda: bool = True):
        super().__init__(model, skeleton, in_features=getattr(model, "in_features", None), mm_per_unit=mm_per_unit, fps=fps,
                         map_cuda=map_cuda)
        options = getattr(model, "opt", None)
        self.input_n = int(getattr(model, "input_n", getattr(options, "input_n", 10)))
        self.output_n = int(getattr(model, "output_n", getattr(options, "output_n", 25)))
        self.observed_frames = self.input_n

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        history = self.to_model(observed[:, -self.input_n:])
        pieces = []
        produced = 0
        while produced < horizon:
            out = self.call_model(history, input_n=self.input_n, output_n=self.output_n)
            forecast = pgbig_forecast(out, self.input_n, self.output_n)
            pieces.append(forecast)
            produced += forecast.shape[1]
            history = torch.cat([history, forecast], dim=1)[:, -self.input_n:]
        return self.from_model(torch.cat(pieces, dim=1)[:, :horizon], observed)
