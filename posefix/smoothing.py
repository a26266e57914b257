"""Temporal smoothers as repair stages: the denoising baselines 3D pose estimator users reach for.

Missing joints are filled by linear interpolation first; with ``denoise=True`` every joint is then
smoothed in time (without it observed joints are kept, and the stage is plain interpolation).

- ``SavitzkyGolay``: a local polynomial fit (scipy.signal.savgol_filter), window 7 and order 2 by
  default, the smoother estimator authors recommend; it uses the frames on both sides (offline).
- ``OneEuro``: the One-Euro filter (Casiez et al., CHI 2012), causal, with a cut-off that rises with
  the speed so slow motion is smoothed hard and fast motion lags little; made for live input.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from posefix.baselines import interpolate_missing
from posefix.errors import PosefixInputError
from posefix.stages import RepairResult, RepairStage


class SavitzkyGolay(RepairStage):
    """Savitzky-Golay smoothing of every joint coordinate in time (``denoise=True``), missing joints interpolated."""

    name = "savitzky-golay"
    denoises = True
    options = ("denoise",)

    def __init__(self, window: int = 7, order: int = 2):
        if not (isinstance(window, int) and window >= 3 and window % 2 == 1):
            raise PosefixInputError(f"the Savitzky-Golay window must be an odd number of frames >= 3, got {window!r}")
        if not (isinstance(order, int) and 0 <= order < window):
            raise PosefixInputError(f"the Savitzky-Golay order must be between 0 and window - 1, got {order!r}")
        self.window, self.order = window, order

    def repair_batch(self, positions, mask, confidence=None, denoise: bool = False) -> RepairResult:
        filled = interpolate_missing(positions, mask).astype(np.float32)
        frames = filled.shape[-3]
        # A sequence shorter than the window is fitted over all its frames (an odd count, above the order).
        window = min(self.window, frames if frames % 2 else frames - 1)
        if not denoise or window <= self.order:
            return RepairResult(positions=filled)
        smoothed = savgol_filter(filled, window, self.order, axis=-3, mode="interp")
        return RepairResult(positions=smoothed.astype(np.float32))


class OneEuro(RepairStage):
    """The One-Euro filter on every joint coordinate (``denoise=True``), causal, missing joints interpolated.

    ``min_cutoff`` (Hz) is the cut-off at rest, ``beta`` (per mm/s) how fast it rises with the speed,
    ``derivative_cutoff`` (Hz) smooths the speed estimate. The defaults had the lowest MPJPE on Human3.6M's
    validation subject (S11, 25-frame windows at 25 fps, the ``estimator`` corruption) over min_cutoff
    0.5-5 Hz x beta 0-0.03.
    """

    name = "one-euro"
    denoises = True
    reads_rate = True
    options = ("denoise",)

    def __init__(self, min_cutoff: float = 2.0, beta: float = 0.003, derivative_cutoff: float = 1.0, fps: float | None = None):
        for label, value in (("min_cutoff", min_cutoff), ("derivative_cutoff", derivative_cutoff)):
            if not (np.isfinite(value) and value > 0):
                raise PosefixInputError(f"the One-Euro {label} must be a positive frequency in Hz, got {value!r}")
        if not (np.isfinite(beta) and beta >= 0):
            raise PosefixInputError(f"the One-Euro beta must be >= 0, got {beta!r}")
        self.min_cutoff, self.beta, self.derivative_cutoff = float(min_cutoff), float(beta), float(derivative_cutoff)
        self.default_fps = fps

    def repair_batch(self, positions, mask, confidence=None, denoise: bool = False, fps: float | None = None) -> RepairResult:
        filled = interpolate_missing(positions, mask).astype(np.float64)
        if not denoise:
            return RepairResult(positions=filled.astype(np.float32))
        rate = fps if fps is not None else self.default_fps
        if rate is None:
            raise PosefixInputError("the One-Euro filter needs the input's frame rate: pass fps= (or OneEuro(fps=...))")
        return RepairResult(positions=one_euro(filled, rate, self.min_cutoff, self.beta, self.derivative_cutoff).astype(np.float32))


def _smoothing_factor(cutoff, fps: float):
    tau = 1.0 / (2 * np.pi * cutoff)
    return 1.0 / (1.0 + tau * fps)


def one_euro(values: np.ndarray, fps: float, min_cutoff: float, beta: float, derivative_cutoff: float) -> np.ndarray:
    """(..., T, J, 3) -> the One-Euro filtered signal, frame by frame (frame t uses frames <= t only)."""
    signal = np.moveaxis(values, -3, 0)
    out = np.empty_like(signal)
    out[0] = signal[0]
    speed = np.zeros_like(signal[0])
    alpha_speed = _smoothing_factor(derivative_cutoff, fps)
    for t in range(1, len(signal)):
        speed = alpha_speed * (signal[t] - out[t - 1]) * fps + (1 - alpha_speed) * speed
        alpha = _smoothing_factor(min_cutoff + beta * np.abs(speed), fps)
        out[t] = alpha * signal[t] + (1 - alpha) * out[t - 1]
    return np.moveaxis(out, 0, -3)
