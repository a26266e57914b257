"""Turn any function or model call into a ``Predictor``."""

from __future__ import annotations

from typing import Callable

import torch

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.validate import check_count, check_fps


class CallablePredictor:
    """Wrap ``fn(observed, horizon) -> forecast`` on (B, O, J, 3) / (B, H, J, 3) mm tensors.

    >>> predictor = CallablePredictor(lambda obs, h: obs[:, -1:].repeat(1, h, 1, 1), skeleton="cmu25", observed_frames=1)
    """

    def __init__(self, fn: Callable[[torch.Tensor, int], torch.Tensor], *, skeleton: str, fps: float = 25.0,
                 observed_frames: int = 1, name: str | None = None):
        if not callable(fn):
            raise PosefixInputError(f"CallablePredictor needs a callable, got {type(fn).__name__}")
        skeletons.get(skeleton)
        self.fn, self.skeleton, self.fps = fn, skeleton, check_fps(fps)
        self.observed_frames = check_count(observed_frames, "observed_frames")
        self.name = name or getattr(fn, "__name__", "callable")

    def predict(self, observed: torch.Tensor, horizon: int) -> torch.Tensor:
        with torch.inference_mode():
            out = self.fn(observed[:, -self.observed_frames:], horizon)
        return torch.as_tensor(out, dtype=observed.dtype)


BUILTIN = {
    "zero-velocity": "posefix.adapters.baselines:ZeroVelocity",
    "constant-velocity": "posefix.adapters.baselines:ConstantVelocity",
    "mlp": "posefix.models.forecaster:pretrained_mlp",
    "tcd": "posefix.models.tcd:pretrained_tcd",
}


def load_predictor(spec: str, *, skeleton: str = "cmu25", fps: float = 25.0):
    """A predictor from a built-in name (``zero-velocity``, ``constant-velocity``, ``mlp``, ``tcd``) or ``MODULE:FACTORY``.

    A factory is called with no arguments and must return an object that
    honours the ``Predictor`` protocol.
    """
    import importlib

    from posefix.stages import Predictor

    target = BUILTIN.get(spec, spec)
    if ":" not in target:
        raise PosefixInputError(f"unknown predictor {spec!r}; use one of {', '.join(BUILTIN)} or MODULE:FACTORY")
    module_name, _, attribute = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise PosefixInputError(f"cannot import {module_name!r} for predictor {spec!r}: {exc}") from None
    factory = getattr(module, attribute, None)
    if factory is None:
        raise PosefixInputError(f"module {module_name!r} has no {attribute!r}")
    predictor = factory(skeleton=skeleton, fps=fps) if spec in BUILTIN else factory()
    if not isinstance(predictor, Predictor):
        raise PosefixInputError(f"{spec} did not return a Predictor (needs skeleton, fps, observed_frames and predict)")
    return predictor
