"""``Pipeline(pre=..., predictor=..., post=...)``: repair, forecast, refine, each stage optional."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from posefix.baselines import interpolate_missing
from posefix.errors import PosefixInputError
from posefix.sequence import Sequence
from posefix.stages import MaskAwarePredictor, Predictor, RefineStage, RepairStage, predictor_key
from posefix.validate import check_confidence, check_count, check_fps, check_mask, check_output, check_positions, check_seed


@dataclass
class PipelineResult:
    """Arrays keep the batch layout of the input: (T, J, 3) in, (T, J, 3) out."""

    repaired: np.ndarray  # observed frames after the repair stage (the input if there is none)
    mask: np.ndarray  # the observation mask that was used
    forecast: np.ndarray | None  # the predictor's raw forecast
    refined: np.ndarray | None  # the refine stage's output
    uncertainty: np.ndarray | None = None  # per repaired joint, mm, when the repair stage gives one
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    refined_samples: np.ndarray | None = None  # (S, ...) the samples of a stochastic refine stage
    repaired_samples: np.ndarray | None = None  # (S, ...) the samples of a stochastic repair stage

    @property
    def final(self) -> np.ndarray | None:
        """The best forecast available: refined if there is a refine stage, else raw."""
        return self.refined if self.refined is not None else self.forecast


class Pipeline:
    """Join a repair stage, any ``Predictor`` and a refine stage.

    >>> pipe = Pipeline(pre=LinearInterpolation(), predictor=ZeroVelocity("cmu25"))
    >>> out = pipe(positions, horizon=25)     # NaN marks missing joints
    >>> out.repaired, out.forecast, out.timings
    """

    def __init__(self, pre: RepairStage | None = None, predictor: Predictor | None = None, post: RefineStage | None = None):
        if pre is not None and not isinstance(pre, RepairStage):
            raise PosefixInputError(f"pre must be a repair stage (e.g. Repairer or LinearInterpolation), got {type(pre).__name__}")
        if predictor is not None and not isinstance(predictor, Predictor):
            raise PosefixInputError(
                f"predictor must honour the Predictor protocol (skeleton, fps, observed_frames, predict), got {type(predictor).__name__}; "
                "wrap a plain function with posefix.adapters.CallablePredictor"
            )
        if post is not None and not isinstance(post, RefineStage):
            raise PosefixInputError(f"post must be a refine stage, got {type(post).__name__}")
        if post is not None and predictor is None:
            raise PosefixInputError("a refine stage needs a predictor whose forecast it refines")
        if pre is None and predictor is None:
            raise PosefixInputError("a Pipeline needs at least a repair stage or a predictor")
        self.pre, self.predictor, self.post = pre, predictor, post
        stages = [s for s in (pre, predictor, post) if s is not None]
        skeletons = {s.skeleton for s in stages if getattr(s, "skeleton", None)}
        if len(skeletons) > 1:
            raise PosefixInputError(f"the stages disagree on the skeleton: {', '.join(sorted(skeletons))}")
        self.skeleton = skeletons.pop() if skeletons else None
        # Every stage sees the same frames: stages made for one rate must agree on it.
        rates = {type(s).__name__: check_fps(s.fps, f"{type(s).__name__}.fps") for s in stages if s.fps is not None}
        if len(set(rates.values())) > 1:
            listed = ", ".join(f"{name} {rate:g} fps" for name, rate in rates.items())
            raise PosefixInputError(f"the stages disagree on the frame rate ({listed}); use stages made for one rate")
        self.fps = next(iter(rates.values()), None)

    def __call__(self, positions, mask=None, *, horizon: int = 25, fps: float | None = None, confidence=None,
                 seed: int | None = None, repair_options: dict | None = None) -> PipelineResult:
        """Run the stages on (T, J, 3) or (B, T, J, 3) mm positions, or a ``Sequence``.

        ``fps`` is the input's rate (default: the stages' own, or the sequence's); every stage is told it.
        ``seed`` fixes the draws of stochastic stages. ``repair_options`` go to the repair stage (those in its
        ``options``, e.g. ``{"samples": 5, "denoise": True}`` for a Repairer). The caller's arrays are never changed.
        """
        if isinstance(positions, Sequence):
            mask = positions.mask if mask is None else mask
            confidence = positions.confidence if confidence is None else confidence
            fps = positions.fps if fps is None else fps
            if self.skeleton and positions.skeleton != self.skeleton:
                raise PosefixInputError(f"the sequence is on skeleton {positions.skeleton!r}, the pipeline on {self.skeleton!r}")
            positions = positions.positions
        values = check_positions(positions, self.skeleton, min_frames=2)
        observed = check_mask(mask, values)
        conf = check_confidence(confidence, observed)
        seed = check_seed(seed)
        rate = self._check_rate(fps)
        if self.predictor is not None:
            horizon = check_count(horizon, "horizon")
            self._check_length(values)
        single = values.ndim == 3
        if single:
            values, observed = values[None], observed[None]
            conf = None if conf is None else conf[None]
        timings: dict[str, float] = {}
        uncertainty = repaired_samples = None
        forecast = refined = refined_samples = None
        if repair_options and self.pre is None:
            raise PosefixInputError("repair_options were given but the pipeline has no repair stage")
        if self.pre is not None:
            start = time.perf_counter()
            result = self.pre.repair(values, observed, confidence=conf, fps=rate, seed=seed, **(repair_options or {}))
            timings["pre"] = time.perf_counter() - start
            repaired, uncertainty, repaired_samples = result.positions, result.uncertainty, result.samples
        elif not observed.all() and isinstance(self.predictor, MaskAwarePredictor) and self.predictor.reads_missing:
            # A predictor that repairs its own observation (TCD) gets the incomplete one with its mask.
            start = time.perf_counter()
            out = self.predictor.forecast(values, observed, horizon=horizon, seed=seed)
            timings["predictor"] = time.perf_counter() - start
            forecast = _check_forecast(out.positions, values, horizon, self.predictor)
            # Frames before the ones it read are filled by interpolation.
            repaired = interpolate_missing(values, observed).astype(np.float32)
            last = min(values.shape[1], out.repaired.shape[1])
            repaired[:, -last:] = out.repaired[:, -last:]
        else:
            if not observed.all():
                raise PosefixInputError(
                    f"{int((~observed).sum())} joints are missing and the pipeline has no repair stage; "
                    "add pre=Repairer.from_pretrained(...) or pre=LinearInterpolation()"
                )
            repaired = values
        if self.predictor is not None:
            if forecast is None:
                start = time.perf_counter()
                # The predictor gets its own copy: one that works in place changes nothing of ours or the caller's.
                context = torch.from_numpy(np.array(repaired[:, -self.predictor.observed_frames:], dtype=np.float32))
                out = self.predictor.predict(context, horizon)
                forecast = _check_forecast(out, repaired, horizon, self.predictor)
                timings["predictor"] = time.perf_counter() - start
            if self.post is not None:
                start = time.perf_counter()
                # A refine stage fitted per predictor is told which one made the forecast.
                named = {"predictor": predictor_key(self.predictor)} if "predictor" in self.post.options else {}
                out = self.post.refine(repaired, forecast, fps=rate, seed=seed, **named)
                refined, refined_samples = np.asarray(out.positions, dtype=np.float32), out.samples
                check_output(refined, type(self.post).__name__, forecast.shape)
                timings["post"] = time.perf_counter() - start
        unbatch = (lambda a: None if a is None else a[0]) if single else (lambda a: a)
        unbatch_samples = (lambda a: None if a is None else a[:, 0]) if single else (lambda a: a)
        return PipelineResult(
            repaired=unbatch(repaired), mask=unbatch(observed), forecast=unbatch(forecast), refined=unbatch(refined),
            uncertainty=unbatch(uncertainty), timings=timings,
            refined_samples=unbatch_samples(refined_samples), repaired_samples=unbatch_samples(repaired_samples),
        )

    def _check_rate(self, fps) -> float | None:
        """The input's rate: the one given, else the stages' own; a stage made for another is refused."""
        if fps is None:
            return self.fps
        rate = check_fps(fps)
        if self.fps is not None and abs(rate - self.fps) > 1e-6:
            raise PosefixInputError(
                f"the input is at {rate:g} fps but the pipeline's stages expect {self.fps:g} fps; "
                f"resample it first (posefix.io.resample)"
            )
        return rate

    def _check_length(self, values: np.ndarray) -> None:
        needed = int(self.predictor.observed_frames)
        if values.shape[-3] < needed:
            raise PosefixInputError(f"the predictor reads the last {needed} observed frames; the input has only {values.shape[-3]}")


def _check_forecast(out, repaired: np.ndarray, horizon: int, predictor) -> np.ndarray:
    array = out.detach().cpu().numpy() if torch.is_tensor(out) else np.asarray(out)
    expected = (repaired.shape[0], horizon) + repaired.shape[2:]
    name = f"{type(predictor).__name__}.predict"
    check_output(array, name, expected)
    return array.astype(np.float32)
