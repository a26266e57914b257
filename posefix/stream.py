"""Live repair: push one frame at a time, get the repaired frame back, causally (no later frame is used).

    stream = posefix.Stream.from_pretrained("cmu25")  # the shipped cmu25 stream Repairer
    for frame in camera:                              # (J, 3) mm, NaN where the detector lost a joint
        repaired = stream.push(frame).position

Each push repairs the last ``window`` frames seen (the model's window) and returns the newest one, so memory
is bounded by the window and the latency by one repair of one window. A frame whose joints are all seen and
exact comes back as it went in. ``forecast(predictor, horizon)`` forecasts from the frames held.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from posefix.errors import PosefixInputError
from posefix.stages import RepairStage
from posefix.validate import check_fps


@dataclass
class StreamFrame:
    position: np.ndarray  # (J, 3) mm, complete
    uncertainty: np.ndarray | None  # (J,) mm, 0 where observed exactly
    observed: np.ndarray  # (J,) which joints the frame itself saw


class Stream:
    def __init__(self, stage: RepairStage, *, fps: float | None = None, window: int | None = None,
                 samples: int | None = 1, seed: int | None = 0, stream_settings: bool = True, **options):
        """``stage`` repairs each window (a Repairer, or any repair stage); ``fps`` is the stream's rate (default: the
        model's); ``window`` the frames kept (default: the model's window); ``samples`` the samples averaged per
        frame (1 keeps the latency lowest); ``stream_settings`` runs the stage as it runs in a stream (its
        ``for_stream()``: the Repairer's projections take fewer sweeps), False runs it as given."""
        config = getattr(stage, "config", None)
        self.stage = stage.for_stream() if stream_settings and isinstance(stage, RepairStage) else stage
        self.fps = check_fps(fps if fps is not None else getattr(config, "fps", 25.0))
        self.window = int(window or getattr(config, "window", 50))
        if self.window < 2:
            raise PosefixInputError(f"a stream keeps at least 2 frames, got window={self.window}")
        if "samples" in stage.options and samples is not None:
            options["samples"] = samples
        unknown = sorted(set(options) - set(stage.options))
        if unknown:
            raise PosefixInputError(f"{type(stage).__name__} takes no option {', '.join(unknown)}")
        self.options, self.seed = options, seed
        self._positions: deque = deque(maxlen=self.window)
        self._masks: deque = deque(maxlen=self.window)
        self._confidence: deque = deque(maxlen=self.window)
        self._joints: int | None = None

    @classmethod
    def from_pretrained(cls, name_or_path: str = "cmu25", **kwargs) -> Stream:
        """A stream of a shipped Repairer: a skeleton name plays its stream model where one is shipped (a narrower
        network, for a push within a frame's budget; posefix.hub.stream_model), else its offline model; a model
        name or folder plays that model. ``kwargs`` go to the constructor."""
        from posefix.hub import stream_model
        from posefix.models import Repairer

        return cls(Repairer.from_pretrained(stream_model(name_or_path)), **kwargs)

    def push(self, position, confidence=None) -> StreamFrame:
        """Repair the newest frame from it and the frames before it."""
        frame = np.asarray(position, dtype=np.float32)
        if frame.ndim != 2 or frame.shape[-1] != 3:
            raise PosefixInputError(f"a frame is (joints, 3), got {frame.shape}")
        if self._joints is None:
            self._joints = frame.shape[0]
        elif frame.shape[0] != self._joints:
            raise PosefixInputError(f"this stream has {self._joints} joints a frame, this frame {frame.shape[0]}")
        seen = np.isfinite(frame).all(axis=-1)
        trust = np.ones(len(frame), np.float32) if confidence is None else np.asarray(confidence, np.float32)
        if trust.shape != seen.shape or not np.all(np.isfinite(trust)) or trust.min() < 0 or trust.max() > 1:
            raise PosefixInputError(f"a frame's confidence is ({len(frame)},) in [0, 1], got {np.shape(confidence)}")
        self._positions.append(np.where(seen[:, None], frame, np.nan))
        self._masks.append(seen & (trust > 0))
        self._confidence.append(np.where(seen, trust, 0.0))
        masks = np.stack(self._masks)
        if masks[-1].all() and np.all(self._confidence[-1] >= 1):
            return StreamFrame(self._positions[-1].copy(), np.zeros(len(frame), np.float32), seen)
        if not masks.any() or len(masks) < 2:
            # Nothing to repair from yet: the first frames come back as they are seen, the rest held missing.
            return StreamFrame(np.nan_to_num(self._positions[-1]), None, seen)
        confidence = np.stack(self._confidence) if confidence is not None else None
        result = self.stage.repair(np.stack(self._positions), masks, confidence=confidence, fps=self.fps, seed=self.seed,
                                   **self.options)
        uncertainty = None if result.uncertainty is None else result.uncertainty[-1]
        return StreamFrame(result.positions[-1], uncertainty, seen)

    def held(self) -> tuple[np.ndarray, np.ndarray]:
        """The frames held (T, J, 3) with NaN, and their mask (T, J)."""
        if not self._positions:
            raise PosefixInputError("nothing has been pushed yet")
        return np.stack(self._positions), np.stack(self._masks)

    def forecast(self, predictor, horizon: int) -> np.ndarray:
        """(horizon, J, 3) mm from the repaired frames held, by any ``Predictor`` at the stream's rate."""
        import torch

        positions, mask = self.held()
        if len(positions) < predictor.observed_frames:
            raise PosefixInputError(f"the predictor reads {predictor.observed_frames} frames; {len(positions)} pushed so far")
        repaired = self.stage.repair(positions, mask, fps=self.fps, seed=self.seed, **self.options).positions
        context = torch.from_numpy(repaired[-predictor.observed_frames:][None].astype(np.float32))
        out = predictor.predict(context, horizon)
        return np.asarray(out.detach().cpu().numpy() if torch.is_tensor(out) else out, np.float32)[0]
