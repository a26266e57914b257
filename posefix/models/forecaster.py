"""A small learned forecaster of our own: residual MLP blocks over DCT coefficients.

In the spirit of siMLPe (a clean-room design): the observed frames, relative to
the last one (with ``pose_input``, the poses themselves), go to the DCT domain;
blocks mix along the coefficient axis and along the joint features; a final
linear map gives the future frames as offsets from the last observed pose (with
``mirror_average``, averaged with the mirror image of the forecast of the
mirrored observation). An untrained network predicts zero offsets, i.e. it
starts as Zero-Velocity. Trained on clean windows only, it
stands in for a typical frozen model in the benchmark and examples.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.models.base import FORMAT_VERSION, PretrainedModel
from posefix.train.loop import update_average

MIRROR_STEP = "mirror-average"


def dct_matrix(n: int) -> torch.Tensor:
    """Orthonormal DCT-II matrix (n, n): coefficients = D @ signal."""
    k = torch.arange(n, dtype=torch.float64)[:, None]
    i = torch.arange(n, dtype=torch.float64)[None]
    d = torch.cos(math.pi * (i + 0.5) * k / n) * math.sqrt(2.0 / n)
    d[0] /= math.sqrt(2.0)
    return d.float()


class ForecasterConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    format_version: int = FORMAT_VERSION
    kind: str = "forecaster"
    skeleton: str = "cmu25"
    fps: float = Field(25.0, gt=0)
    observed: int = Field(50, ge=2)
    future: int = Field(25, ge=1)
    width: int = Field(256, ge=1)
    depth: int = Field(4, ge=1)
    scale_mm: float = Field(100.0, description="offsets are divided by this before the network")
    mirror_average: bool = Field(False, description="forecast the observation and its mirror image (left and right "
                                 "swapped) and average the two (the mirrored one mirrored back)")
    pose_input: bool = Field(False, description="the network reads the observed poses themselves, not their offsets "
                             "from the last frame: the first DCT coefficient then carries the mean pose as well, so "
                             "the network knows where the limbs are, not only how they moved")
    weights_sha256: str | None = None
    training: dict = Field(default_factory=dict)


class _Block(nn.Module):
    def __init__(self, coefficients: int, features: int, width: int):
        super().__init__()
        self.norm_t = nn.LayerNorm(features)
        self.temporal = nn.Linear(coefficients, coefficients)
        self.norm_f = nn.LayerNorm(features)
        self.feature = nn.Sequential(nn.Linear(features, width), nn.GELU(), nn.Linear(width, features))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, F)
        x = x + self.temporal(self.norm_t(x).transpose(1, 2)).transpose(1, 2)
        return x + self.feature(self.norm_f(x))


class DCTMLPNetwork(nn.Module):
    def __init__(self, config: ForecasterConfig):
        super().__init__()
        features = 3 * skeletons.get(config.skeleton).num_joints
        self.register_buffer("dct", dct_matrix(config.observed), persistent=False)
        self.blocks = nn.Sequential(*[_Block(config.observed, features, config.width) for _ in range(config.depth)])
        self.head = nn.Linear(config.observed, config.future)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        """offsets (B, O, F) from the last frame (with ``pose_input``, the poses) -> future offsets (B, H, F)."""
        coefficients = self.dct @ inputs
        return self.head(self.blocks(coefficients).transpose(1, 2)).transpose(1, 2)


class MLPForecaster(PretrainedModel, kind="forecaster", config=ForecasterConfig):
    """A ``Predictor``: reads the last ``observed`` frames, forecasts ``future`` at a time."""

    name = "mlp"

    def __init__(self, config: ForecasterConfig, network: nn.Module | None = None):
        self.config = config
        self.skeleton, self.fps, self.observed_frames = config.skeleton, config.fps, config.observed
        self.network = network if network is not None else DCTMLPNetwork(config)
        self.network.eval()

    def active_steps(self) -> list[str]:
        """The inference steps around the network that this model runs (``without`` switches one off)."""
        return [MIRROR_STEP] if self.config.mirror_average else []

    def without(self, step: str) -> MLPForecaster:
        """The same network without one of its ``active_steps``: what the step buys."""
        if step != MIRROR_STEP:
            raise PosefixInputError(f"unknown forecaster step {step!r}; the forecaster has {MIRROR_STEP!r}")
        plain = MLPForecaster(self.config.model_copy(update={"mirror_average": False}), self.network)
        plain.name = self.name
        return plain

    def _mirrored(self, positions: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(skeletons.get(self.skeleton).mirror(positions.numpy()))

    def _forecast(self, history: torch.Tensor) -> torch.Tensor:
        step = self.forward_offsets(history)
        if self.config.mirror_average:  # mirroring is an involution: the mirrored forecast mirrored back
            step = 0.5 * (step + self._mirrored(self.forward_offsets(self._mirrored(history))))
        return step

    def forward_offsets(self, observed: torch.Tensor) -> torch.Tensor:
        """(B, O, J, 3) mm -> (B, future, J, 3) mm, differentiable (for training)."""
        b, o, j, _ = observed.shape
        last = observed[:, -1:]
        inputs = ((observed if self.config.pose_input else observed - last) / self.config.scale_mm).reshape(b, o, j * 3)
        future = self.network(inputs).reshape(b, -1, j, 3) * self.config.scale_mm
        return last + future

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        if observed.shape[1] < self.observed_frames:
            raise PosefixInputError(f"the forecaster reads {self.observed_frames} observed frames, got {observed.shape[1]}")
        history = observed[:, -self.observed_frames:].float()
        pieces, produced = [], 0
        with torch.inference_mode():
            while produced < horizon:  # longer horizons: feed the forecast back
                step = self._forecast(history)
                pieces.append(step)
                produced += step.shape[1]
                history = torch.cat([history, step], dim=1)[:, -self.observed_frames:]
        return torch.cat(pieces, dim=1)[:, :horizon].to(observed.dtype)


def pretrained_mlp(skeleton: str = "cmu25", fps: float = 25.0) -> MLPForecaster:
    """Factory for ``--predictor mlp``: the shipped forecaster for ``skeleton``."""
    model = MLPForecaster.from_pretrained(skeleton)
    if abs(model.fps - fps) > 1e-6:
        raise PosefixInputError(f"the shipped forecaster runs at {model.fps} fps; the input is at {fps} fps")
    return model


def train_forecaster(windows: np.ndarray, config: ForecasterConfig, *, iterations: int, batch_size: int = 64,
                     lr: float = 1e-3, seed: int = 0, mirror_perm: np.ndarray | None = None, velocity_weight: float = 0.0,
                     horizon_power: float = 0.0, ema: float = 0.0, time_reversed: bool = False, on_step=None,
                     validation: np.ndarray | None = None, check_every: int = 0, on_check=None) -> MLPForecaster:
    """Fit on clean (N, L, J, 3) mm windows, L >= observed + future, each batch item read at a random start within
    its window (windows L - observed - future + 1 frames apart then cover every start). The loss is the mean
    per-joint error, future frame h weighted by h ** -horizon_power (mean weight 1: the far frames' large errors
    would otherwise set most of the gradient), plus ``velocity_weight`` times the error of the frame-to-frame
    motion; with ``time_reversed`` each batch item is played backward with probability 1/2 (motion read backward is
    motion too: twice the distinct windows); with ``ema`` the model returned holds the exponential moving average of
    the weights. With ``validation`` windows (N, observed + future, J, 3) and ``check_every``, the weights are scored
    on them every ``check_every`` steps and at the end (``validation_error``), ``on_check(step, error)`` is told each
    score, and the best-scoring weights are returned: the step count is chosen on held-out motion, not fixed in
    advance."""
    span = config.observed + config.future
    if windows.shape[1] < span:
        raise ValueError(f"training windows of {windows.shape[1]} frames are shorter than {span} observed + future frames")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    weights = torch.arange(1, config.future + 1, dtype=torch.float32) ** -horizon_power
    weights = (weights / weights.mean())[None, :, None]
    model = MLPForecaster(config)
    network = model.network.train()
    average = copy.deepcopy(network).eval() if ema else None
    optimizer = torch.optim.AdamW(network.parameters(), lr=lr, weight_decay=1e-4)
    checking = validation is not None and check_every > 0
    best_error, best_state = math.inf, None
    for step in range(iterations):
        for group in optimizer.param_groups:
            group["lr"] = lr * 0.5 * (1 + math.cos(math.pi * step / iterations))
        picked = rng.integers(0, len(windows), batch_size)
        if windows.shape[1] > span:
            starts = rng.integers(0, windows.shape[1] - span + 1, batch_size)
            batch = windows[picked[:, None], starts[:, None] + np.arange(span)]
        else:
            batch = windows[picked]
        if mirror_perm is not None:
            flip = rng.random(batch_size) < 0.5
            mirrored = batch[flip][:, :, mirror_perm]
            mirrored[..., 0] *= -1
            batch[flip] = mirrored
        if time_reversed:
            backward = rng.random(batch_size) < 0.5
            batch[backward] = batch[backward][:, ::-1]
        batch = torch.from_numpy(batch)
        observed, future = batch[:, : config.observed], batch[:, config.observed:]
        pred = model.forward_offsets(observed)
        loss = (torch.linalg.norm(pred - future, dim=-1) * weights).mean()
        if velocity_weight:
            last = observed[:, -1:]
            motion = torch.diff(torch.cat([last, pred], dim=1), dim=1) - torch.diff(torch.cat([last, future], dim=1), dim=1)
            loss = loss + velocity_weight * torch.linalg.norm(motion, dim=-1).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if average is not None:
            update_average(average, network, ema, step)
        if on_step:
            on_step(step, loss.item())
        if checking and ((step + 1) % check_every == 0 or step + 1 == iterations):
            scored = MLPForecaster(config, copy.deepcopy(average if average is not None else network))
            error = validation_error(scored, validation)
            if on_check:
                on_check(step + 1, error)
            if error < best_error:
                best_error, best_state = error, scored.network
    if best_state is not None:
        model.network = best_state
    else:
        model.network = (average if average is not None else network).eval()
    return model


def validation_error(model: MLPForecaster, windows: np.ndarray, batch: int = 512) -> float:
    """Mean per-joint error (mm) over the future frames of clean (N, observed + horizon, J, 3) windows (a horizon
    longer than the network's ``future`` is forecast by feeding the forecast back, as at run time)."""
    o = model.config.observed
    horizon = windows.shape[1] - o
    errors = []
    for start in range(0, len(windows), batch):
        chunk = torch.from_numpy(np.ascontiguousarray(windows[start:start + batch], dtype=np.float32))
        forecast = model.predict(chunk[:, :o], horizon)
        errors.append(torch.linalg.norm(forecast - chunk[:, o:], dim=-1).mean(dim=(1, 2)))
    return float(torch.cat(errors).mean())
