"""Stand-ins for HRI's and PGBIG's models, and the contract checks every stage and predictor must pass.

``check_repair_stage`` and ``check_predictor`` assert the stage contract on real motion; run them on your
own stages and predictors. The stand-ins are for tests and examples without the official code.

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

import numpy as np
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


# --- contract checks: every stage and predictor, the same way (as scikit-learn checks its estimators) ---

def check_repair_stage(stage, positions: np.ndarray, *, fps: float | None = None) -> None:
    """Assert that a repair stage honours the stage contract on ``positions`` (T, J, 3), complete real motion in mm.

    Checked: shapes (one sequence and a batch), finite output, observed joints kept exactly, values under a
    False mask ignored, the caller's arrays unchanged, seeds reproducible, the rate contract, clear errors
    for bad input, and the declared capabilities (``uncertainty`` when ``reports_uncertainty``).
    """
    from posefix.errors import PosefixInputError
    from posefix.stages import RepairResult, RepairStage

    assert isinstance(stage, RepairStage), f"{type(stage).__name__} is not a RepairStage"
    rate = fps if fps is not None else (stage.fps or 25.0)
    clean = np.asarray(positions, np.float32)
    mask = np.random.default_rng(0).random(clean.shape[:2]) > 0.3
    mask[-1, 0] = False
    holes = np.where(mask[..., None], clean, np.nan).astype(np.float32)
    before = holes.copy()
    out = stage.repair(holes, fps=rate, seed=0)
    assert isinstance(out, RepairResult)
    np.testing.assert_array_equal(holes, before, err_msg="repair changed the caller's array")
    assert out.positions.shape == clean.shape and np.isfinite(out.positions).all()
    np.testing.assert_array_equal(out.positions[mask], clean[mask], err_msg="observed joints moved")
    garbage = np.where(mask[..., None], clean, 1234.5).astype(np.float32)
    mask_before = mask.copy()
    masked = stage.repair(garbage, mask, fps=rate, seed=0)
    np.testing.assert_array_equal(mask, mask_before, err_msg="repair changed the caller's mask")
    np.testing.assert_allclose(masked.positions, out.positions, atol=1e-4, err_msg="values under a False mask were read")
    again = stage.repair(holes, fps=rate, seed=0)
    np.testing.assert_array_equal(again.positions, out.positions, err_msg="the same seed gave another result")
    batch = stage.repair(np.stack([holes, holes]), fps=rate, seed=0)
    assert batch.positions.shape == (2,) + clean.shape
    if stage.reports_uncertainty:
        assert out.uncertainty is not None and out.uncertainty.shape == mask.shape
        assert np.isfinite(out.uncertainty).all() and (out.uncertainty[mask] == 0).all()
    if stage.fps is None:
        assert stage.repair(holes, fps=2 * rate, seed=0).positions.shape == clean.shape
    else:
        _raises(PosefixInputError, lambda: stage.repair(holes, fps=2 * stage.fps))
    bad = holes.copy()
    bad[0, 0, 0] = np.inf
    _raises(PosefixInputError, lambda: stage.repair(bad))
    _raises(PosefixInputError, lambda: stage.repair(holes[:, :-1]) if stage.skeleton else stage.repair(holes[:1]))
    _raises(PosefixInputError, lambda: stage.repair(holes, no_such_option=1))
    _raises(PosefixInputError, lambda: stage.repair(np.full_like(holes, np.nan)))


def check_predictor(predictor, positions: np.ndarray, horizon: int = 10) -> None:
    """Assert that ``predictor`` honours the Predictor protocol on ``positions`` (T, J, 3), complete real motion in mm,
    with T at least ``predictor.observed_frames`` + 5: declared attributes, output shape and finiteness, the
    caller's tensor unchanged, only the last ``observed_frames`` frames read, and its place in a Pipeline."""
    from posefix import skeletons
    from posefix.errors import PosefixInputError
    from posefix.pipeline import Pipeline
    from posefix.stages import Predictor

    assert isinstance(predictor, Predictor), f"{type(predictor).__name__} does not honour the Predictor protocol"
    skeletons.get(predictor.skeleton)
    assert float(predictor.fps) > 0 and int(predictor.observed_frames) >= 1
    clean = torch.from_numpy(np.asarray(positions, np.float32))[None]
    before = clean.clone()

    def predict(observed):
        torch.manual_seed(0)  # a stochastic predictor draws from torch's generator
        return predictor.predict(observed, horizon)

    out = predict(clean)
    assert torch.equal(clean, before), "predict changed the caller's tensor"
    assert tuple(out.shape) == (1, horizon) + tuple(clean.shape[2:]) and torch.isfinite(out).all()
    earlier = clean.clone()
    earlier[:, : -predictor.observed_frames] += 500.0
    torch.testing.assert_close(predict(earlier), out, msg="frames before observed_frames were read")
    torch.manual_seed(0)
    result = Pipeline(predictor=predictor)(np.asarray(positions, np.float32), horizon=horizon, fps=predictor.fps)
    np.testing.assert_allclose(result.forecast, out[0].numpy(), rtol=1e-5, atol=1e-3)
    _raises(PosefixInputError, lambda: Pipeline(predictor=predictor)(positions, horizon=horizon, fps=predictor.fps * 2))


def _raises(kind, call) -> None:
    try:
        call()
    except kind:
        return
    raise AssertionError(f"expected {kind.__name__}")
