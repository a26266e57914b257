"""The Refiner: moves any external forecast toward realistic motion, given the observation.

The network diffuses the correction to the external forecast over a window of
observed + future frames (the observation is the condition and is never
changed), each future frame's correction divided by its typical size at that
horizon. The forecast is the starting point of the reverse process: sampling
begins at step ``strength * (T - 1)`` from the forecast noised to that level
(a zero correction plus noise) and denoises with the observation as
condition. ``strength=1`` is a forecast of its own that only reads the external
one as a hint; small strengths stay close to it. A fitted ``horizon_blend`` then
keeps, at each future frame, only the share of the correction that helped the
predictors it was fitted on (posefix.train.horizon_blend). A fitted ``tcd_gate``
last moves the refined forecast toward TCD's own forecast of the observation, by a
share looked up per future frame from the size of the Refiner's whole correction
there (before the blend): a forecast the Refiner would move far is likely a weak
predictor's (posefix.train.tcd_gate). For a predictor it was fitted on, named by the
caller (a Pipeline names its predictor), the gate has shares of that predictor's own.
"""

from __future__ import annotations

import hashlib

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator

from posefix.diffusion import NetworkConfig, build_network, make_sampler
from posefix.errors import PosefixInputError
from posefix.models.base import PretrainedModel
from posefix.models.conditional import ConditionalDenoiser, DiffusionModelConfig
from posefix.stages import RefineResult, RefineStage
from posefix.validate import check_count, check_output


BLEND_STEP = "horizon-blend"
GATE_STEP = "tcd-gate"


class RefinerNormalisation(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mean_pose: list[list[float]] = Field(description="(J, 3) mean training pose, mm")
    position_scale: float = Field(description="std of training positions around the mean pose, mm")
    residual_scale_by_horizon: list[float] = Field(
        description="RMS (mm, per coordinate) of the training forecasts' error at each future frame")


class TCDGate(BaseModel):
    """Per future frame, the share of the way from the refined forecast to TCD's, by the size of the Refiner's
    whole correction of the forecast (before any horizon blend)."""

    model_config = ConfigDict(extra="forbid")

    tcd: str = Field(description="the TCD forecaster (name or folder) whose forecast the refined one is moved toward")
    tcd_sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="the sha256 of that TCD's weights")
    edges: list[list[float]] = Field(description="[bin edge][future frame] size of the correction (mm, mean over "
                                     "joints) between the bins, increasing")
    shares: list[list[float]] = Field(description="[bin][future frame] share of the way to TCD's forecast, in [0, 1]")
    predictors: dict[str, list[float]] = Field({}, description="per predictor fitted on, by its key "
                                               "(posefix.stages.predictor_key): [future frame] share of the way to "
                                               "TCD's forecast, used instead of the bins when the caller names it")
    fitted_on: dict = Field({}, description="what the shares were chosen on (posefix.train.tcd_gate)")

    @model_validator(mode="after")
    def _shapes(self) -> TCDGate:
        frames = {len(row) for row in self.edges + self.shares}
        if len(self.shares) != len(self.edges) + 1 or len(frames) != 1:
            raise ValueError("tcd_gate needs one more row of shares than of edges, every row one value a future frame")
        if not all(0.0 <= w <= 1.0 for row in self.shares for w in row):
            raise ValueError("tcd_gate shares must lie in [0, 1]")
        for key, row in self.predictors.items():
            if len(row) != len(self.shares[0]) or not all(0.0 <= w <= 1.0 for w in row):
                raise ValueError(f"tcd_gate predictors[{key!r}] needs one share in [0, 1] a future frame")
        if np.any(np.diff(np.asarray(self.edges, np.float64), axis=0) < 0):
            raise ValueError("tcd_gate edges must increase from one row to the next")
        return self

    def share(self, correction: np.ndarray, predictor: str | None = None) -> np.ndarray:
        """(B, F') mm -> (B, F') shares; frames beyond the fitted ones use the last fitted frame's. A predictor the
        gate was fitted for has its own shares, whatever the correction."""
        if predictor in self.predictors:  # one bin: no edges
            own = np.asarray(self.predictors[predictor], np.float32)[None]
            return gate_share(np.zeros((0, own.shape[1])), own, correction)
        return gate_share(np.asarray(self.edges, np.float64).reshape(len(self.edges), len(self.shares[0])),
                          np.asarray(self.shares, np.float32), correction)


def gate_share(edges: np.ndarray, shares: np.ndarray, correction: np.ndarray) -> np.ndarray:
    """Edges (K, F), shares (K + 1, F), correction size (B, F') mm -> (B, F') the share of each window's bin."""
    out = np.empty(correction.shape, np.float32)
    for f in range(correction.shape[1]):
        k = min(f, shares.shape[1] - 1)
        out[:, f] = shares[np.searchsorted(edges[:, k], correction[:, f], side="right"), k]
    return out


def correction_size(forecast: np.ndarray, refined: np.ndarray) -> np.ndarray:
    """(B, F, J, 3) twice -> (B, F) mm: how far the refined forecast is from the forecast, mean over joints."""
    return np.linalg.norm(refined - forecast, axis=-1).mean(axis=-1)


class RefinerConfig(DiffusionModelConfig):
    kind: str = "refiner"
    observed: int = Field(50, ge=2)
    future: int = Field(25, ge=1)
    network: NetworkConfig = NetworkConfig(kind="frames", frames=75)
    default_strength: float = 0.8
    normalisation: RefinerNormalisation
    forecasts: list[str] = Field(default_factory=list, description="the forecasts it was trained to refine")
    horizon_blend: list[float] | None = Field(None, description="per future frame, the share of the correction kept "
                                              "(fitted on validation windows; None: all of it)")
    tcd_gate: TCDGate | None = Field(None, description="moves the refined forecast toward TCD's by the size of "
                                     "the Refiner's correction (fitted on validation windows; None: not at all)")

    @model_validator(mode="after")
    def _blend_per_future_frame(self) -> RefinerConfig:
        blend = self.horizon_blend
        if blend is not None and (len(blend) != self.future or not all(0.0 <= w <= 1.0 for w in blend)):
            raise ValueError(f"horizon_blend needs {self.future} shares in [0, 1], got {blend}")
        return self


class Refiner(ConditionalDenoiser, RefineStage, PretrainedModel, kind="refiner", config=RefinerConfig):
    """Refine a frozen predictor's forecast; the ``post`` stage of ``Pipeline``.

    >>> refiner = Refiner.from_pretrained("cmu25")
    >>> refined = refiner.refine(observed, forecast).positions   # (B, H, J, 3) mm
    """

    name = "refiner"
    stochastic = True
    options = ("strength", "steps", "samples", "predictor")

    def __init__(self, config: RefinerConfig, network: torch.nn.Module | None = None):
        self.config = config
        self.skeleton, self.fps = config.skeleton, config.fps
        self.network = network if network is not None else build_network(config.network)
        self.network.eval()
        self._setup_diffusion()
        scale = np.ones(config.observed + config.future, np.float32)
        scale[config.observed:] = config.normalisation.residual_scale_by_horizon
        self._scale = torch.from_numpy(scale)[None, :, None, None]  # (1, W, 1, 1) mm
        self.blend = config.horizon_blend is not None
        self.gate = config.tcd_gate is not None
        self._tcd = None
        self._tcd_forecast: dict = {}  # the gate's last TCD forecast, shared with the copies without() makes
        self._last_sample: dict = {}  # the network's last seeded correction, held until the next call and shared likewise
        self._reuses_sample = False  # only the copies read it: the model itself may be trained on in between

    def active_steps(self) -> list[str]:
        """The fitted inference steps this Refiner runs, in order."""
        return [step for step, on in ((BLEND_STEP, self.blend), (GATE_STEP, self.gate)) if on]

    def correction_kept(self) -> np.ndarray:
        """(F,) share of the correction kept at each future frame: the horizon blend's, or all of it."""
        return np.asarray(self.config.horizon_blend if self.blend else [1.0] * self.config.future, np.float32)

    def without(self, step: str) -> Refiner:
        """A copy without one inference step (the same network): what the step buys."""
        if step not in (BLEND_STEP, GATE_STEP):
            raise PosefixInputError(f"unknown inference step {step!r}; the Refiner has {BLEND_STEP} and {GATE_STEP}")
        copy = Refiner(self.config, self.network)
        copy.blend, copy.gate, copy._tcd = self.blend and step != BLEND_STEP, self.gate and step != GATE_STEP, self._tcd
        copy._tcd_forecast, copy._last_sample, copy._reuses_sample = self._tcd_forecast, self._last_sample, True
        return copy

    def gate_tcd(self):
        """The TCD forecaster of the gate, loaded once and checked against the sha256 the gate was fitted with."""
        if self._tcd is None:
            from posefix.hub import resolve, sha256_of, WEIGHTS
            from posefix.models.tcd import TCD

            gate = self.config.tcd_gate
            folder = resolve(gate.tcd, "tcd")
            if sha256_of(folder / WEIGHTS) != gate.tcd_sha256:
                raise PosefixInputError(f"the Refiner's TCD gate was fitted with TCD weights {gate.tcd_sha256[:12]}..., "
                                        f"but {gate.tcd!r} ({folder}) has others; use the TCD it names or refit the gate "
                                        "(posefix train --recipe), or run without it (Refiner.without('tcd-gate'))")
            self._tcd = TCD.from_pretrained(folder)
        return self._tcd

    def _gated(self, context: np.ndarray, draws: np.ndarray, size: np.ndarray, seed: int | None,
               predictor: str | None) -> np.ndarray:
        """Samples (S, B, H, J, 3) moved toward TCD's forecast of ``context`` by the gate's shares for the
        correction sizes (B, H), or for the predictor named."""
        # Refining one observation for several predictors (a benchmark, a comparison) needs TCD's forecast once.
        key = (hashlib.sha256(np.ascontiguousarray(context).tobytes()).hexdigest(), context.shape, draws.shape[2], seed)
        if seed is not None and self._tcd_forecast.get("key") == key:
            tcd = self._tcd_forecast["positions"]
        else:
            tcd = self.gate_tcd().forecast(context, horizon=draws.shape[2], seed=seed).positions
            if seed is not None:  # unseeded calls draw afresh each time
                self._tcd_forecast.update(key=key, positions=tcd)
        share = self.config.tcd_gate.share(size, predictor)[None, :, :, None, None]
        return draws + share * (tcd[None] - draws)

    # --- the conditioning window (shared with training) ---
    def window_condition(self, observed: torch.Tensor, forecast: torch.Tensor):
        """(B, O, J, 3) + (B, F, J, 3) -> guess (B, W, J, 3), mask and confidence (B, W, J)."""
        guess = torch.cat([observed, forecast], dim=1)
        mask = torch.zeros(guess.shape[:3], device=guess.device)
        mask[:, : self.config.observed] = 1.0
        return guess, mask, mask

    def start_step(self, strength: float) -> int:
        return int(round(strength * (self.config.diffusion_steps - 1)))

    @torch.inference_mode()
    def _sample(self, observed: np.ndarray, forecast: np.ndarray, strength, steps, samples, generator) -> np.ndarray:
        """One window per row: observed (N, O, J, 3), forecast (N, F, J, 3) -> the whole correction of each
        sample (S, N, F, J, 3), before any horizon blend."""
        obs = torch.from_numpy(observed).repeat(samples, 1, 1, 1)
        fut = torch.from_numpy(forecast).repeat(samples, 1, 1, 1)
        guess, mask, confidence = self.window_condition(obs, fut)
        start = self.start_step(strength)
        sampler = make_sampler(self.schedule, steps, start=start)
        # The forecast noised to the start step: its correction (zero) plus noise at that level.
        _, noise_level = self.schedule.signal_and_noise(torch.tensor([start]))
        x = noise_level * torch.randn(guess.shape, generator=generator)
        residual = sampler.sample(lambda x_t, t: self.predict_clean(x_t, t, guess, mask, confidence), x, generator)
        return (self._scale * residual)[:, self.config.observed:].numpy().reshape((samples,) + forecast.shape)

    def _sample_once(self, observed: np.ndarray, forecast: np.ndarray, strength, steps, samples, generator) -> np.ndarray:
        """``_sample``, or, in a copy from ``without``, the last result of the model it came from for the same inputs,
        settings and generator state (the generator then left as that call left it): the copy refining the same
        forecast with the same seed draws what the full model drew, so what a fitted step buys costs no second pass
        of the network."""
        keeps = not self._reuses_sample and bool(self.active_steps())  # kept only where a copy without a step can differ
        if generator is None or not (keeps or self._reuses_sample):
            return self._sample(observed, forecast, strength, steps, samples, generator)
        digest = hashlib.sha256(observed.tobytes() + forecast.tobytes() + generator.get_state().numpy().tobytes())
        key = (digest.hexdigest(), observed.shape, forecast.shape, strength, steps, samples)
        if self._reuses_sample and self._last_sample.get("key") == key:
            generator.set_state(self._last_sample["state"])
            return self._last_sample["correction"]
        correction = self._sample(observed, forecast, strength, steps, samples, generator)
        if keeps:
            self._last_sample.update(key=key, correction=correction, state=generator.get_state())
        return correction

    # --- public API ---
    def refine(self, observed, forecast, *, fps: float | None = None, seed: int | None = None,
               strength: float | None = None, steps: int | None = None, samples: int | None = None,
               predictor: str | None = None, **unknown) -> RefineResult:
        """Refine ``forecast`` (B, H, J, 3) given the complete ``observed`` frames (B, O, J, 3), mm,
        at the model's frame rate (``fps``, when given, must be it); (T, J, 3) arrays work too. Forecasts
        longer than the model's horizon are refined a chunk at a time, each conditioned on the frames before it.
        ``predictor`` (posefix.stages.predictor_key, as a Pipeline passes it) names who made the forecast: a TCD
        gate fitted for that predictor uses its own shares."""
        obs, fut, single, seed = self.check_call(observed, forecast, fps, seed, unknown)
        strength = self.config.default_strength if strength is None else float(strength)
        steps = self.config.default_steps if steps is None else check_count(steps, "steps")
        samples = self.config.default_samples if samples is None else check_count(samples, "samples")
        if not 0.0 < strength <= 1.0:
            raise PosefixInputError(f"strength must be in (0, 1], got {strength}")
        if steps > self.config.diffusion_steps:
            raise PosefixInputError(f"steps must be between 1 and {self.config.diffusion_steps}, got {steps}")
        generator = torch.Generator().manual_seed(seed) if seed is not None else None
        context = _last_frames(obs, self.config.observed)
        blend = self.correction_kept()
        pieces, sizes = [], []
        for begin in range(0, fut.shape[1], self.config.future):
            chunk = fut[:, begin:begin + self.config.future]
            padded = _last_frames(chunk[:, ::-1], self.config.future)[:, ::-1]  # a short last chunk is held
            correction = self._sample_once(np.ascontiguousarray(context), np.ascontiguousarray(padded), strength, steps,
                                           samples, generator)[:, :, : chunk.shape[1]]
            if self.gate:  # the gate reads the whole correction's size
                sizes.append(correction_size(chunk, chunk + correction.mean(axis=0)))
            draws = chunk[None] + correction * blend[: chunk.shape[1], None, None]
            pieces.append(draws)
            context = _last_frames(np.concatenate([context, draws.mean(axis=0)], axis=1), self.config.observed)
        draws = np.concatenate(pieces, axis=2).astype(np.float32)
        if self.gate:
            size = np.concatenate(sizes, axis=1)
            draws = self._gated(_last_frames(obs, self.config.observed), draws, size, seed, predictor).astype(np.float32)
        check_output(draws, "the Refiner")
        result = RefineResult(positions=draws.mean(axis=0), samples=draws)
        return RefineResult(result.positions[0], result.samples[:, 0]) if single else result

    def refine_batch(self, observed: np.ndarray, forecast: np.ndarray) -> np.ndarray:
        return self.refine(observed, forecast).positions


def _last_frames(frames: np.ndarray, count: int) -> np.ndarray:
    """The last ``count`` frames of (B, T, J, 3); fewer are padded by holding the first."""
    if frames.shape[1] >= count:
        return frames[:, -count:]
    pad = np.repeat(frames[:, :1], count - frames.shape[1], axis=1)
    return np.concatenate([pad, frames], axis=1)
