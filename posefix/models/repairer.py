"""The Repairer: conditional diffusion over observed frames that fills missing joints.

The diffused quantity is the correction to a first guess (linear interpolation
of the observed joints, optionally continuing the motion into the gaps at the
window's ends), divided by the correction's typical size for the span
of each gap (so a one-frame gap and a ten-frame gap both have unit-sized
targets). The network sees the noisy correction, the guess, the mask and the
confidence, and predicts v; an untrained network returns the guess unchanged.
Observed joints are kept exactly unless ``denoise=True`` (or a confidence
below 1 lets them move).
"""

from __future__ import annotations

import copy as copy_module
import functools

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from posefix import skeletons
from posefix.baselines import first_guess, interpolate_missing, interpolation_span
from posefix.body_frame import frame_joints, from_pelvis_frame, pelvis_rotations, to_pelvis_frame
from posefix.diffusion import NetworkConfig, build_network, make_sampler
from posefix.errors import PosefixInputError
from posefix.io.dataset import dataset_of
from posefix.models.base import PretrainedModel
from posefix.models.calibration import UncertaintyCalibration, joint_speed, noise_level
from posefix.models.conditional import ConditionalDenoiser, DiffusionModelConfig
from posefix.models.end_correction import EndCorrection, EndCorrectionConfig
from posefix.models.gap_blend import GapBlendConfig
from posefix.rigid import SWEEPS, RigidLengths, enforce_rigid_lengths, guess_on_rigid_lengths, measured_lengths, spheres_hold
from posefix.skeletons import LIMBS
from posefix.smoothing import SavitzkyGolay
from posefix.stages import RepairResult, RepairStage
from posefix.validate import check_confidence, check_count, check_fps, check_mask, check_output, check_positions, check_seed

# The confidence the network is trained to read as "observed but noisy" (1 means exact).
NOISY_CONFIDENCE = 0.5
# Rigid lengths seen to vary by more than this (mm, std over frames) mark an observation as noisy;
# seen joints this far off a fixed-point sphere mean the input is not in the training's body frame.
RIGID_TOLERANCE_MM = 5.0
STREAM_RIGID_SWEEPS = 10  # a stream's projections: see Repairer.for_stream
# Windows sampled in one batch: bounds memory whatever the sequence's length.
WINDOW_CHUNK = 128
# Longer sequences are repaired in segments of this many frames (with context either side): the working memory
# then stays flat in the length.
SEGMENT_FRAMES = 4096
# A gap crossing a segment's cut is held whole in the segment's context up to this many frames.
MAX_GAP_REACH = 4 * SEGMENT_FRAMES


class Normalisation(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mean_pose: list[list[float]] = Field(description="(J, 3) mean training pose, mm")
    position_scale: float = Field(description="std of training positions around the mean pose, mm")
    residual_scale_by_span: list[float] = Field(
        description="RMS (mm, per coordinate) of the correction to the first guess, indexed by the span of "
        "the gap interpolation bridges (posefix.baselines.interpolation_span); index 0 is the observation noise")


# The hand-made steps around the network's one forward pass, in the order a repair runs them. Windowing and
# blending, the rate handling and the blend of observations by confidence are the repair itself, not steps.
INFERENCE_STEPS = {
    "stretch-noise-detection": "joints labelled exact whose bones stretch are treated as noisy observations (the network "
                               "reads them at the noisy confidence; they are kept as given unless denoised)",
    "sparse-window-fallback": "a window that sees too little takes linear interpolation across its gap",
    "mirroring": "a window occluded mostly on limbs training never hid is repaired as its mirror image",
    "edge-continuation": "a gap at a window's end starts from a damped continuation of the edge motion",
    "rigid-guess": "the first guess of the missing joints is moved onto the rigid lengths",
    "span-scaling": "the diffused correction is scaled by the size expected for its gap's span",
    "unseen-joint-interpolation": "a joint a window never sees is interpolated across the whole gap",
    "gap-blend": "of exact input, the missing joints keep a fitted share of the network's departure from linear "
                 "interpolation, by joint, gap position and span (posefix.models.gap_blend)",
    "rigid-projection": "the repaired joints are moved onto the skeleton's rigid lengths",
    "end-correction": "the fitted linear correction of the missing joints in the last frames",
    "calibrated-uncertainty": "the reported uncertainty is the calibrated radius, not the samples' spread",
}


# Steps added after shipped models listed theirs: they run for every model unless switched off (Repairer.without).
RUNTIME_STEPS = {
    "body-frame": "each frame is turned into the pelvis frame the model was trained in, and the repair turned back "
                  "(posefix.body_frame)",
    "steady-up": "an exact sequence's pelvis frame takes each frame's x axis from its hips and the up axis from the mean "
                 "over a model window of frames, not from each frame's spine, which bends (posefix.body_frame)",
    "temporal-smoothing": "a denoised sequence's repair is smoothed in time (Savitzky-Golay, 0.2 s either side, order 2), so "
                          "the network's noise-driven jitter from frame to frame does not reach the output",
}
BODY_FRAME_STEP, STEADY_UP_STEP, SMOOTHING_STEP = RUNTIME_STEPS
# Chosen on Human3.6M's validation subject (S11, estimator noise, 25 fps): 4-7 frames either side gave the same
# MPJPE and acceleration error, 3 a larger acceleration error, 10 a larger MPJPE.
SMOOTHING_HALF_SECONDS = 0.2
SMOOTHING_ORDER = 2


def run_order(listed: list[str], runtime: list[str]) -> list[str]:
    """A model's listed steps with the runtime ones it runs, in the order a repair runs them."""
    steps = list(listed)
    if SMOOTHING_STEP in runtime:  # after the network's repair, before anything that moves it onto rigid lengths
        after = [i for i, step in enumerate(steps) if step in ("rigid-projection", "end-correction", "calibrated-uncertainty")]
        steps.insert(after[0] if after else len(steps), SMOOTHING_STEP)
    frame = [step for step in (BODY_FRAME_STEP, STEADY_UP_STEP) if step in runtime]
    return frame + steps


class RepairerConfig(DiffusionModelConfig):
    kind: str = "repairer"
    window: int = Field(50, ge=2)
    future_frames: int = Field(0, description="trailing frames of each window that training always hid (a forecasting block)")
    future_decay: float | None = Field(None, description="first guess of those frames: damped velocity with this decay "
                                       "per frame (posefix.baselines.extrapolate_future); None holds the last frame")
    edge_decay: float | None = Field(None, gt=0, le=1, description="first guess of the gaps at a window's ends: damped velocity with "
                                     "this decay per frame (posefix.baselines.extrapolate_edges); None holds the edge observation")
    network: NetworkConfig = NetworkConfig()
    normalisation: Normalisation
    rigid: RigidLengths | None = Field(None, description="joint pairs at a fixed distance in the training data; repaired "
                                       "joints are moved onto those lengths (None: not enforced)")
    rigid_guess: bool = Field(False, description="the first guess of the missing joints is moved onto the rigid lengths too "
                              "(posefix.rigid.guess_on_rigid_lengths), as in training")
    occluded_limbs: list[str] | None = Field(None, description="the limbs training hid as whole-limb occlusions, on one side "
                                             "of the body only (posefix.corrupt.LIMB_OCCLUSIONS); a window missing "
                                             "far more on their mirror images is repaired mirrored (Repairer.mirrored_windows)")
    # The network was trained on motion played at 0.6-1.6 times its speed: input at 1/1.6 to 1/0.6 times
    # the model's rate looks like such motion frame for frame.
    min_rate_ratio: float = Field(0.625, gt=0, le=1, description="input slower than this multiple of fps gets frames "
                                  "interpolated between its own until it is at least fps (Repairer.upsampling)")
    max_rate_ratio: float = Field(1.667, ge=1, description="input at up to this multiple of fps is repaired at its own "
                                  "rate, frame for frame; faster input in interleaved phases (Repairer.rate_phases)")
    bridge_seconds: float = Field(0.12, ge=0, description="input faster than max_rate_ratio: gaps between observations "
                                  "at most this long are linearly interpolated and kept (at least one phase frame)")
    min_seen_fraction: float = Field(0.2, ge=0, le=1, description="a window in which fewer of its frames observe anything "
                                     "takes linear interpolation across the gap instead of the network's repair")
    trained_from_step: int = Field(0, ge=0, description="the least noisy diffusion step training drew: samplers that "
                                   "would call a less noisy one are not offered (Repairer.offered_steps)")
    inference: list[str] = Field(list(INFERENCE_STEPS), description="the hand-made steps around the network that "
                                 "repair runs, in this order (INFERENCE_STEPS says what each does); leave one out to "
                                 "switch it off (`posefix bench --task repair --ablate` scores each)")
    uncertainty: UncertaintyCalibration | None = Field(None, description="the reported uncertainty is this calibrated "
                                                       "radius (posefix.models.calibration); None: the samples' spread")
    gap_blend: GapBlendConfig | None = Field(None, description="the share of the network's repair kept over linear "
                                             "interpolation by joint, gap position and span, fitted on the model's "
                                             "own repairs (posefix.models.gap_blend); None: all of it")
    end_correction: EndCorrectionConfig | None = Field(None, description="a linear correction of the missing joints in "
                                                       "the last frames of a repair at the model's rate, fitted on the "
                                                       "model's own repairs (posefix.models.end_correction); None: none")

    @model_validator(mode="after")
    def _rigid_fits_the_network(self) -> RepairerConfig:
        if self.rigid is not None:
            self.rigid.check_joints(self.network.joints)
        return self

    @field_validator("inference")
    @classmethod
    def _known_steps(cls, steps: list[str]) -> list[str]:
        unknown = [step for step in steps if step not in INFERENCE_STEPS]
        if unknown:
            raise ValueError(f"unknown inference step {', '.join(map(repr, unknown))}; choose from {', '.join(INFERENCE_STEPS)}")
        order = list(INFERENCE_STEPS)
        if [order.index(step) for step in steps] != sorted(order.index(step) for step in steps) or len(set(steps)) != len(steps):
            raise ValueError(f"inference steps run in the order {', '.join(INFERENCE_STEPS)}; list each once, in that order")
        return steps

    @field_validator("occluded_limbs")
    @classmethod
    def _known_limbs(cls, limbs: list[str] | None) -> list[str] | None:
        unknown = [limb for limb in limbs or () if limb not in LIMBS]
        if unknown:
            raise ValueError(f"unknown limb {', '.join(map(repr, unknown))}; choose from {', '.join(LIMBS)}")
        return limbs


class Repairer(ConditionalDenoiser, RepairStage, PretrainedModel, kind="repairer", config=RepairerConfig):
    """Fill missing (and optionally clean noisy) joints of an observed sequence.

    >>> repairer = Repairer.from_pretrained("cmu25")
    >>> result = repairer.repair(positions)          # NaN marks missing joints
    >>> result.positions, result.uncertainty         # (T, J, 3) mm, (T, J) mm
    """

    name = "repairer"
    denoises = True
    reports_uncertainty = True
    stochastic = True
    options = ("steps", "samples", "denoise", "keep_lengths", "skeleton", "body_frame")

    def __init__(self, config: RepairerConfig, network: torch.nn.Module | None = None):
        self.config = config
        self.skeleton = config.skeleton
        self.fps = None  # any rate (rate_phases)
        self.network = network if network is not None else build_network(config.network)
        self.network.eval()
        self._setup_diffusion()
        self._residual_scale = np.asarray(config.normalisation.residual_scale_by_span, dtype=np.float32)
        self.end_correction = (EndCorrection(config.end_correction, config.network.joints)
                               if config.end_correction is not None else None)
        self.body_frame = True  # turn input into the pelvis frame where the model was trained in it (BODY_FRAME_STEP)
        self.steady_up = True  # an exact sequence's pelvis frame keeps a steady up axis (STEADY_UP_STEP)
        self.temporal_smoothing = True  # smooth a denoised sequence's repair in time (SMOOTHING_STEP)
        self.rigid_sweeps = SWEEPS  # of both projections onto the rigid lengths (posefix.rigid)

    def weight_parts(self) -> dict[str, torch.nn.Module]:
        """The modules a model folder stores, by the prefix of their tensors' names (posefix.hub)."""
        parts = {"": self.network}
        if self.end_correction is not None:
            parts["end_correction."] = self.end_correction
        return parts

    # --- the inference steps (INFERENCE_STEPS) ---
    def runs(self, step: str) -> bool:
        return step in self.config.inference

    def active_steps(self) -> list[str]:
        """The listed steps that can change this model's output (a step needing what it lacks cannot)."""
        c = self.config
        skeleton = skeletons.get(self.skeleton)
        trained = skeleton.limbs(c.occluded_limbs or [])
        both_sides = set(skeleton.mirror_permutation()[trained].tolist()) <= set(trained)
        idle = {"mirroring": not c.occluded_limbs or both_sides, "edge-continuation": c.edge_decay is None,
                "rigid-guess": not c.rigid_guess or c.rigid is None, "rigid-projection": c.rigid is None,
                "stretch-noise-detection": c.rigid is None, "end-correction": self.end_correction is None,
                "gap-blend": c.gap_blend is None,
                "calibrated-uncertainty": c.uncertainty is None}
        in_frame = self.in_pelvis_frame and self.body_frame
        runtime = {BODY_FRAME_STEP: in_frame, STEADY_UP_STEP: in_frame and self.steady_up,
                   SMOOTHING_STEP: self.temporal_smoothing}
        return [step for step in run_order(c.inference, [s for s, on in runtime.items() if on]) if not idle.get(step, False)]

    @property
    def in_pelvis_frame(self) -> bool:
        """Trained in the pelvis frame (Human3.6M's reader zeroes the root rotation) on a skeleton that shows it."""
        return dataset_of(self.skeleton).pelvis_frame and frame_joints(self.skeleton) is not None

    def without(self, step: str) -> Repairer:
        """A copy that skips one inference step (same network and end correction): what the step buys."""
        if step not in INFERENCE_STEPS and step not in RUNTIME_STEPS:
            raise PosefixInputError(f"unknown inference step {step!r}; choose from {', '.join([*RUNTIME_STEPS, *INFERENCE_STEPS])}")
        copy = self.with_config(inference=[s for s in self.config.inference if s != step])
        copy.body_frame = self.body_frame and step != BODY_FRAME_STEP
        copy.steady_up = self.steady_up and step != STEADY_UP_STEP
        copy.temporal_smoothing = self.temporal_smoothing and step != SMOOTHING_STEP
        copy.rigid_sweeps = self.rigid_sweeps
        return copy

    def with_config(self, **update) -> Repairer:
        """A copy with these config fields replaced: the same network and, unless ``end_correction`` is replaced,
        the same fitted end correction (its weights are not in the config)."""
        copy = Repairer(self.config.model_copy(update=update), self.network)
        if "end_correction" not in update:
            copy.end_correction = self.end_correction
        return copy

    def with_rigid_sweeps(self, sweeps: int) -> Repairer:
        """A copy (same network) whose projections onto the rigid lengths take ``sweeps`` Gauss-Seidel sweeps: fewer
        are faster and a little less exact (S11 r-ADE, h36m17 and h36m22, 10 sweeps against 30: +0.01 to +0.02 mm)."""
        copy = copy_module.copy(self)
        copy.rigid_sweeps = check_count(sweeps, "sweeps")
        return copy

    def for_stream(self) -> Repairer:
        """What a ``posefix.Stream`` runs: this model with ``STREAM_RIGID_SWEEPS`` sweeps, for a lower latency a frame."""
        return self.with_rigid_sweeps(min(self.rigid_sweeps, STREAM_RIGID_SWEEPS))

    def first_guess(self, values: np.ndarray, mask: np.ndarray, noisy: np.ndarray | None = None) -> np.ndarray:
        """Linear interpolation of the observed joints of (N, W, J, 3); the gaps at the window's ends and a
        forecasting block continue the motion where the config says so (posefix.baselines.first_guess).
        Windows marked ``noisy`` (N,) hold their edges: a velocity read off noisy observations is mostly noise."""
        c = self.config
        edge_decay = c.edge_decay if self.runs("edge-continuation") else None
        guess = first_guess(values, mask, edge_decay=edge_decay, future_frames=c.future_frames, future_decay=c.future_decay,
                            hold_edges=noisy)
        if c.rigid_guess and c.rigid is not None and self.runs("rigid-guess"):
            guess = guess_on_rigid_lengths(guess, values, mask, c.rigid, RIGID_TOLERANCE_MM, leave=noisy,
                                           iterations=self.rigid_sweeps)
        return guess

    # --- the scale of the diffused correction ---
    def residual_scale(self, mask: np.ndarray, confidence: np.ndarray) -> torch.Tensor:
        """(B, T, J, 1) mm: the expected size of the correction at each entry, from the input alone.

        Dividing by it gives every entry a unit-sized target, so small corrections count as much
        as large ones. In a window with noisy observations (confidence below 1) nothing is
        expected to be more exact than the observation noise.
        """
        span = np.minimum(interpolation_span(mask), len(self._residual_scale) - 1)
        if self.runs("span-scaling"):
            scale = self._residual_scale[span]
        else:  # one size for every gap: the table's mean over the spans, the observation noise where observed
            scale = np.where(span > 0, self._residual_scale[1:].mean(), self._residual_scale[0]).astype(np.float32)
        noisy = ((confidence < 1) & mask).any(axis=(-2, -1))
        scale = np.where(noisy[:, None, None], np.maximum(scale, self._residual_scale[0]), scale)
        return torch.from_numpy(scale.astype(np.float32))[..., None]

    # --- frame rates ---
    def rate_phases(self, fps: float) -> int:
        """How many interleaved phases a sequence at ``fps`` is repaired in (1: frame for frame).

        The network works on frames, not seconds, and was trained on motion played at several speeds, so
        input from ``min_rate_ratio`` to ``max_rate_ratio`` times the model's rate is repaired as it is,
        every observation used exactly (resampling would drop those between the model's frames). Faster
        input is split into k phases (frames p, p + k, ...) no faster than that, each repaired on its own
        after the gaps of at most ``bridge_seconds`` (and at least k frames) are bridged by linear
        interpolation across all phases' observations (``bridge_short_gaps``).
        """
        return max(1, int(np.ceil(fps / (self.config.max_rate_ratio * self.config.fps) - 1e-9)))

    def upsampling(self, fps: float) -> int:
        """How many times denser a sequence at ``fps`` is made before repair (1: not at all): input slower than
        ``min_rate_ratio`` times the model's rate gets frames interpolated between its own (``upsample``) until
        it is at least as fast as the model's; its own frames are then read off the repair."""
        if fps >= self.config.min_rate_ratio * self.config.fps:
            return 1
        return int(np.ceil(self.config.fps / fps - 1e-9))

    def enough_seen(self, mask: np.ndarray, real: np.ndarray | int | None = None) -> np.ndarray:
        """(N,) True for the windows of an (N, W, J) mask the network repairs: at least ``min_seen_fraction`` of
        their ``real`` (N,) frames, those not padding, observe some joint. In a window that sees less, the
        network extrapolates across most of it from one side; linear interpolation across the whole gap does better."""
        real = mask.shape[1] if real is None else real
        if not self.runs("sparse-window-fallback"):
            return mask.any(axis=(1, 2))
        return mask.any(axis=2).sum(axis=1) >= np.maximum(1, self.config.min_seen_fraction * np.asarray(real))

    # --- occlusions on the side training never hid ---
    def mirrored_windows(self, mask: np.ndarray) -> np.ndarray:
        """(N,) True for the windows of an (N, W, J) mask that are repaired as their mirror image.

        Training hid whole limbs on one side only (``config.occluded_limbs``; mirroring the motion
        does not move the benchmark's occlusions), so such a network repairs an occluded left leg far
        worse than a right one. A window whose missing joints lie more than twice as much on the
        mirror images of those limbs as on the limbs themselves is therefore mirrored, repaired and
        mirrored back. Scattered drop-outs hit both sides alike and are left as they are, and so are the
        frames of a forecasting block (``config.future_frames``), hidden on both sides by construction.
        """
        if not self.config.occluded_limbs or not self.runs("mirroring"):
            return np.zeros(len(mask), dtype=bool)
        skeleton = skeletons.get(self.skeleton)
        trained = skeleton.limbs(self.config.occluded_limbs)
        other = skeleton.mirror_permutation()[trained]
        missing = ~mask[:, : mask.shape[1] - self.config.future_frames]
        return missing[..., other].sum(axis=(1, 2)) > 2 * missing[..., trained].sum(axis=(1, 2))

    @torch.inference_mode()
    def _sample_windows(self, values, mask, confidence, noisy, steps, samples, generator) -> np.ndarray:
        """values (N, W, J, 3) with NaN, mask (N, W, J), noisy (N,) -> samples (S, N, W, J, 3) mm."""
        flip = self.mirrored_windows(mask)
        if flip.any():
            skeleton = skeletons.get(self.skeleton)
            perm = skeleton.mirror_permutation()
            values, mask, confidence = values.copy(), mask.copy(), confidence.copy()
            values[flip] = skeleton.mirror(values[flip])
            mask[flip], confidence[flip] = mask[flip][..., perm], confidence[flip][..., perm]
        guess_np = self.first_guess(values, mask, noisy)
        guess = torch.from_numpy(guess_np).repeat(samples, 1, 1, 1)
        scale = self.residual_scale(mask, confidence).repeat(samples, 1, 1, 1)
        mask_t = torch.from_numpy(mask.astype(np.float32)).repeat(samples, 1, 1)
        conf_t = torch.from_numpy((confidence * mask).astype(np.float32)).repeat(samples, 1, 1)
        sampler = make_sampler(self.schedule, steps)
        noise = torch.randn(guess.shape, generator=generator)
        residual = sampler.sample(lambda x, t: self.predict_clean(x, t, guess, mask_t, conf_t), noise, generator)
        out = (guess + scale * residual).numpy().reshape((samples,) + values.shape)
        if flip.any():
            out[:, flip] = skeleton.mirror(out[:, flip])
        return out

    # --- samplers ---
    def offered_steps(self) -> list[int]:
        """The sampler step counts this model answers for: those whose every network call is at a diffusion
        step training drew (a model trained at the noisiest step only offers 1)."""
        return [k for k in range(1, self.config.diffusion_steps + 1) if self._offers(k)]

    def _offers(self, steps: int) -> bool:
        schedule = self.config.diffusion_steps
        if not 1 <= steps <= schedule:
            return False
        called = range(schedule) if steps == schedule else make_sampler(self.schedule, steps).timesteps()
        return min(called) >= self.config.trained_from_step

    def _steps_refusal(self, steps: int) -> str:
        offered = self.offered_steps()
        if not 1 <= steps <= self.config.diffusion_steps:
            return f"steps must be between 1 and {self.config.diffusion_steps}, got {steps}"
        shown = ", ".join(map(str, offered)) if len(offered) <= 5 else f"1 to {offered[-1]}"
        return (f"steps={steps} is not offered: this Repairer was trained at diffusion steps {self.config.trained_from_step}-"
                f"{self.config.diffusion_steps - 1} only, and a {steps}-step sampler would call less noisy steps it never "
                f"learned; use steps {shown} (default {self.config.default_steps})")

    # --- public API ---
    def repair(
        self,
        positions,
        mask=None,
        *,
        confidence=None,
        fps: float | None = None,
        steps: int | None = None,
        samples: int | None = None,
        seed: int | None = None,
        denoise: bool = False,
        keep_lengths: bool = True,
        skeleton: str | None = None,
        body_frame: bool | None = None,
        **unknown,
    ) -> RepairResult:
        options = dict(fps=fps, steps=steps, samples=samples, denoise=denoise, keep_lengths=keep_lengths,
                       skeleton=skeleton, body_frame=body_frame, **unknown)
        shape = np.shape(positions)  # validated once, by the path taken
        if len(shape) >= 3 and shape[-3] > SEGMENT_FRAMES and shape[-3] > SEGMENT_FRAMES + 2 * self._context(fps):
            values = check_positions(positions, self.skeleton, min_frames=2)
            return self._repair_in_segments(values, mask, confidence, seed, options)
        result, _ = self._repair(positions, mask, confidence=confidence, seed=seed, **options)
        return result

    def _context(self, fps) -> int:
        """Frames of context either side of a segment: two windows at the rate the input is repaired at."""
        rate = self.config.fps if fps is None else check_fps(fps)
        return 2 * self.config.window * max(self.rate_phases(rate), 1)

    def _repair_in_segments(self, values, mask, confidence, seed, options) -> RepairResult:
        """A long sequence in segments of about ``SEGMENT_FRAMES`` frames, each repaired with context either side
        that holds every gap crossing its cut whole; only the segment's own frames are kept, written into the
        outputs, so the memory used beyond input and output does not grow with the length. Segment k draws
        with ``seed + k``."""
        observed = check_mask(mask, values)
        conf = check_confidence(confidence, observed)
        single = values.ndim == 3
        if single:
            values, observed = values[None], observed[None]
            conf = None if conf is None else conf[None]
        context = self._context(options["fps"])
        samples = self.config.default_samples if options["samples"] is None else check_count(options["samples"], "samples")
        batch, frames, joints = observed.shape
        positions = np.empty(values.shape, np.float32)
        uncertainty = np.empty(observed.shape, np.float32)
        draws = np.empty((samples,) + values.shape, np.float32)
        cuts = list(range(0, frames, SEGMENT_FRAMES))[1:]
        if cuts and frames - cuts[-1] < SEGMENT_FRAMES // 2:
            cuts.pop()  # no short last segment
        bounds = list(zip([0] + cuts, cuts + [frames]))
        for b in range(batch):
            for k, (start, stop) in enumerate(bounds):
                lo = max(0, start - max(context, _gap_reach(observed[b], start, backward=True)))
                hi = min(frames, stop + max(context, _gap_reach(observed[b], stop - 1, backward=False)))
                if not observed[b, lo:hi].any():  # inside a block missing whole: reach the observations around it
                    seen = np.flatnonzero(observed[b].any(axis=1))
                    lo, hi = min(lo, seen[seen < lo].max(initial=0)), max(hi, seen[seen >= hi].min(initial=frames - 1) + 1)
                part, _ = self._repair(values[b, lo:hi], observed[b, lo:hi], confidence=None if conf is None else conf[b, lo:hi],
                                       seed=None if seed is None else seed + k, **{**options, "samples": samples})
                keep = slice(start - lo, stop - lo)
                positions[b, start:stop] = part.positions[keep]
                uncertainty[b, start:stop] = part.uncertainty[keep]
                draws[:, b, start:stop] = part.samples[:, keep]
        if single:
            return RepairResult(positions[0], uncertainty[0], draws[:, 0])
        return RepairResult(positions, uncertainty, draws)

    def _repair(self, positions, mask=None, *, confidence=None, fps=None, seed=None, steps=None, samples=None,
                denoise=False, keep_lengths=True, skeleton=None, body_frame=None, **unknown):
        """Repair (T, J, 3) or (B, T, J, 3) positions in mm (numpy or torch).

        Values under a False ``mask`` are ignored and may be NaN; with no mask,
        NaN marks missing joints. ``fps`` (default: the model's) is the input's rate: within
        ``min_rate_ratio`` to ``max_rate_ratio`` times the model's it is repaired frame for frame,
        faster in interleaved phases (``rate_phases``), slower upsampled (``upsampling``); no
        observation is dropped. ``steps`` picks the sampler (the schedule length:
        DDPM; fewer: DDIM; only ``offered_steps``), ``samples`` how many samples are averaged. The
        uncertainty (mm per joint) is the radius of ``config.uncertainty`` (the true position lies within it
        with that probability) when the model has one, else the samples' spread. ``denoise`` lets observed joints move;
        a ``confidence`` in [0, 1] per joint blends observation and model.
        ``keep_lengths`` moves the repaired joints onto the skeleton's rigid
        lengths (bones measured where both ends were seen exactly, else the
        training lengths); a model trained with ``rigid_guess`` starts from a first guess on those
        lengths either way, since that is the input it learned from. ``skeleton``, when given, must
        be the model's. A sequence seen to be noisy (a confidence below 1, or bones of exact-labelled
        joints that stretch) holds the gaps at its ends instead of continuing their motion.
        A model with an ``end_correction`` then moves the missing joints of the last frames of each
        sequence with exact observations at the model's rate (posefix.models.end_correction).
        A model trained in the pelvis frame (Human3.6M's) repairs each frame turned into it and returns it turned
        back (posefix.body_frame), so poses from any camera are repaired alike; ``body_frame=False`` skips that
        (default: the model's ``body_frame``). With ``denoise`` (or a confidence below 1) the network's repair is
        smoothed in time before observations are blended in (``SMOOTHING_STEP``; the model's ``temporal_smoothing``).
        """
        self.check_options(unknown)
        if skeleton is not None and skeleton != self.skeleton:
            raise PosefixInputError(
                f"the input is on skeleton {skeleton!r} but this Repairer was trained on {self.skeleton!r}; "
                f"use a {skeleton} model (see `posefix models`) or convert the data to {self.skeleton}"
            )
        values = check_positions(positions, self.skeleton, min_frames=2)
        observed = check_mask(mask, values)
        conf = check_confidence(confidence, observed)
        fps = self.config.fps if fps is None else check_fps(fps)
        steps = self.config.default_steps if steps is None else check_count(steps, "steps")
        samples = self.config.default_samples if samples is None else check_count(samples, "samples")
        if not self._offers(steps):
            raise PosefixInputError(self._steps_refusal(steps))
        seed = check_seed(seed)
        single = values.ndim == 3
        if single:
            values, observed = values[None], observed[None]
            conf = None if conf is None else conf[None]
        if not observed.any(axis=(1, 2)).all():
            raise PosefixInputError("a sequence has every joint missing in every frame; there is nothing to repair from")
        generator = torch.Generator().manual_seed(seed) if seed is not None else None
        # What the network is told about the observed joints: exact (1) or noisy (below 1).
        trust = conf if conf is not None else np.full(observed.shape, NOISY_CONFIDENCE if denoise else 1.0, np.float32)
        exact = observed & (trust >= 1)
        noisy = ((trust < 1) & observed).any(axis=(1, 2))
        denoised = noisy.copy()  # observations the repair may move (kept noisy ones are not smoothed beside)
        original = values
        if self.config.rigid is not None:
            # Lengths do not depend on the frame the poses are seen in: measured before any turn, so that a sequence
            # found noisy has its pelvis frame fitted as a noisy one.
            lengths, stretch, spheres = measured_lengths(self.config.rigid, values, exact, RIGID_TOLERANCE_MM)
            # Joints said to be exact whose bones still stretch are noisy: neither measured nor anchors.
            stretched = (stretch > RIGID_TOLERANCE_MM) & self.runs("stretch-noise-detection")
            noisy = noisy | stretched
            # ... and the network is told so, as training showed it noisy observations; they are still kept as given.
            trust = np.where(stretched[:, None, None] & (trust >= 1), np.float32(NOISY_CONFIDENCE), trust)
        use_frame = self.body_frame if body_frame is None else bool(body_frame)
        rotations = self._pelvis_rotations(values, observed, noisy, fps) if use_frame else None
        if rotations is not None:
            values = to_pelvis_frame(values, rotations)
            if self.config.rigid is not None:  # the fixed-point spheres lie in the pelvis frame
                spheres = spheres_hold(self.config.rigid, values, exact, RIGID_TOLERANCE_MM)
        known = observed
        phases = self.rate_phases(fps) if self.upsampling(fps) == 1 else 1
        if phases > 1:
            # Short gaps are known better from the observations around them than from the network at these
            # rates: they are bridged, then kept like observations.
            gap = max(phases, int(fps * self.config.bridge_seconds + 1e-9))
            bridged = [bridge_short_gaps(values[b], observed[b], trust[b], max_gap=gap, hold_ends=phases - 1)
                       for b in range(len(values))]
            values, known, trust = (np.stack(parts) for parts in zip(*bridged))
            conf = None if conf is None else trust
        draws = self._repair_sequences(values, known, trust, noisy, fps, steps, samples, generator)  # (S, B, T, J, 3)
        repaired = draws.mean(axis=0)
        # How fast the joints move in the network's repair, for the uncertainty (posefix.models.calibration); taken
        # before the steps that move every sample alike, which leave the uncertainty as it is.
        speed = joint_speed(repaired, fps)
        exact_input = ~noisy
        if self.config.gap_blend is not None and self.runs("gap-blend") and exact_input.any():
            shift = self.config.gap_blend.shift(repaired[exact_input], values[exact_input], known[exact_input], fps)
            repaired[exact_input] += shift
            draws[:, exact_input] += shift[None]  # every sample moves with the mean: the spread is unchanged
        if self.temporal_smoothing and denoised.any():
            # The network's repair is smoothed before observations are blended in by their confidence.
            window = 2 * max(1, round(SMOOTHING_HALF_SECONDS * fps)) + 1
            everything = np.ones(repaired[denoised].shape[:-1], bool)
            smoothed = SavitzkyGolay(window, SMOOTHING_ORDER).repair_batch(repaired[denoised], everything, denoise=True)
            shift = smoothed.positions - repaired[denoised]
            repaired[denoised] += shift
            draws[:, denoised] += shift[None]  # every sample moves with the mean: the spread is unchanged
        keep = np.ones_like(known, dtype=np.float32) if conf is None else conf
        if denoise:
            keep = np.zeros_like(keep)
        keep = (keep * known)[..., None]
        clean_values = np.nan_to_num(values)
        repaired = keep * clean_values + (1 - keep) * repaired
        # In place from here on: the samples are the one array that grows with the length.
        draws *= 1 - keep
        draws += keep * clean_values
        if keep_lengths and self.config.rigid is not None and self.runs("rigid-projection"):
            lengths = np.where(stretched[:, None], self.config.rigid.reference_lengths, lengths)
            exact = exact & ~stretched[:, None, None]
            projected = enforce_rigid_lengths(repaired, 1 - keep[..., 0], self.config.rigid, lengths=lengths, anchors=exact,
                                              spheres=spheres | stretched[:, None], iterations=self.rigid_sweeps)
            draws += (projected - repaired)[None]  # every sample moves with the mean: the spread is unchanged
            repaired = projected
        if (self.end_correction is not None and self.runs("end-correction") and fps == self.config.fps and exact_input.any()
                and len(repaired[0]) >= self.end_correction.config.context):
            # Fitted on exact observations 1/fps apart; a noisy sequence or another rate keeps its repair.
            frames = self.end_correction.config.frames
            shift = self.end_correction(repaired[exact_input], observed[exact_input])
            repaired[exact_input, -frames:] += shift
            draws[:, exact_input, -frames:] += shift[None]
        if rotations is not None:
            repaired = from_pelvis_frame(repaired, rotations)
            for sample in draws:
                sample[:] = from_pelvis_frame(sample, rotations)
            # Observations kept exactly, not turned there and back (bridged gaps are kept too, but have no
            # observation to copy: they come back turned).
            kept = ((keep[..., 0] >= 1) & observed)[None, ..., None]
            as_given = np.nan_to_num(original)[None]
            np.copyto(repaired, as_given[0], where=kept[0])
            np.copyto(draws, as_given, where=kept)
        check_output(repaired, "the Repairer")
        # What the uncertainty is made of: the samples' spread, each gap's span, the sequence's noise level and the
        # share of each frame's joints missing (posefix.models.calibration).
        spread = _spread(draws)
        span = interpolation_span(known)
        level = np.broadcast_to(noise_level(values, known)[:, None, None], spread.shape)
        missing_share = np.broadcast_to(1.0 - known.mean(axis=-1, keepdims=True), spread.shape)
        features = (spread, span, level, speed, missing_share)
        if self.config.uncertainty is not None and self.runs("calibrated-uncertainty"):
            spread = self.config.uncertainty.radius(spread, span, level, speed, np.arange(spread.shape[-1]), missing_share)
        spread = np.where(keep[..., 0] >= 1, 0.0, spread)  # joints kept exactly have no spread (not rounding noise)
        result = RepairResult(positions=repaired.astype(np.float32), uncertainty=spread.astype(np.float32),
                              samples=draws.astype(np.float32, copy=False))
        if single:
            result = RepairResult(result.positions[0], result.uncertainty[0], result.samples[:, 0])
            features = tuple(f[0] for f in features)
        return result, features

    def repair_batch(self, positions, mask, confidence=None) -> RepairResult:
        return self.repair(positions, mask, confidence=confidence)

    def _pelvis_rotations(self, values, observed, noisy, fps) -> np.ndarray | None:
        """Each frame's rotation into the pelvis frame, for a model trained in it (None: not one, or the input
        never shows the joints that fix that frame; it is then repaired as it comes). A noisy sequence's rotations
        are fitted to one model window of frames at a time; an exact one's up axis is averaged over one
        (``STEADY_UP_STEP``)."""
        if not self.in_pelvis_frame:
            return None
        joints = frame_joints(self.skeleton)
        mean_pose = np.asarray(self.config.normalisation.mean_pose, np.float64)
        window = max(1, round(self.config.window * fps / self.config.fps))
        steady = np.where(noisy, 0, window) if self.steady_up else None
        return pelvis_rotations(values, observed, mean_pose, joints, pool=np.where(noisy, window, 1), steady=steady)

    def _repair_sequences(self, values, observed, conf, noisy, fps, steps, samples, generator) -> np.ndarray:
        """Sequences (B, T, J, 3) at ``fps`` -> samples (S, B, T, J, 3), upsampled first (``upsampling``) or in
        interleaved phases (``rate_phases``, their short gaps already bridged)."""
        up = self.upsampling(fps)
        if up > 1:
            dense = [upsample(values[b], observed[b], conf[b], up) for b in range(len(values))]
            dense_values, dense_mask, dense_conf = (np.stack(parts) for parts in zip(*dense))
            return self._repair_sequences(dense_values, dense_mask, dense_conf, noisy, fps * up, steps, samples,
                                          generator)[:, :, ::up]
        # Interpolation across whole gaps, made only if some window needs it (most inputs never do).
        interpolated = functools.cache(lambda: interpolate_missing(values, observed).astype(np.float32))
        phases = self.rate_phases(fps)
        if phases == 1:
            return self._repair_frames(values, observed, conf, noisy, interpolated, steps, samples, generator)
        out = np.empty((samples,) + values.shape, np.float32)
        for p in range(min(phases, values.shape[1])):
            out[:, :, p::phases] = self._repair_frames(values[:, p::phases], observed[:, p::phases], conf[:, p::phases],
                                                       noisy, lambda p=p: interpolated()[:, p::phases], steps, samples,
                                                       generator)
        return out

    def _repair_frames(self, values, observed, conf, noisy, interpolated, steps, samples, generator) -> np.ndarray:
        """(B, T, J, 3) frame for frame -> samples (S, B, T, J, 3): one window padded in front, or windows
        overlapping by half blended with triangular weights, sampled in chunks of ``WINDOW_CHUNK`` so memory does
        not grow with their number. A window that sees too little (``enough_seen``) takes ``interpolated()`` (linear
        interpolation across the gap, from the whole sequence), its samples spread by the correction size
        expected for a gap that long."""
        window, frames = self.config.window, values.shape[1]
        pad = max(0, window - frames)
        if pad:
            # Short sequences are padded as missing before their first frame.
            values = np.concatenate([np.full(values.shape[:1] + (pad,) + values.shape[2:], np.nan, np.float32), values], axis=1)
            observed = np.concatenate([np.zeros(observed.shape[:1] + (pad,) + observed.shape[2:], bool), observed], axis=1)
            conf = np.concatenate([np.zeros(conf.shape[:1] + (pad,) + conf.shape[2:], np.float32), conf], axis=1)

        @functools.cache
        def fallback() -> np.ndarray:  # the interpolation, padded like the values
            return np.concatenate([np.repeat(interpolated()[:, :1], pad, axis=1), interpolated()], axis=1)

        length = values.shape[1]
        starts = list(range(0, length - window + 1, window // 2))
        if starts[-1] != length - window:
            starts.append(length - window)
        windows = [(b, start) for b in range(len(values)) for start in starts]
        ramp = np.minimum(np.arange(1, window + 1), np.arange(window, 0, -1)).astype(np.float32)
        total = np.zeros((samples,) + values.shape, np.float32)
        weight = np.zeros(length, np.float32)
        for start in starts:
            weight[start:start + window] += ramp
        for i in range(0, len(windows), WINDOW_CHUNK):
            chunk = windows[i:i + WINDOW_CHUNK]

            def cut(array, chunk=chunk):
                return np.stack([array[b, s:s + window] for b, s in chunk])

            m = cut(observed)
            seen = self.enough_seen(m, real=window - np.maximum(pad - np.array([s for _, s in chunk]), 0))
            draws = np.empty((samples, len(chunk), window) + values.shape[2:], np.float32)
            if seen.any():
                draws[:, seen] = self._sample_windows(cut(values)[seen], m[seen], cut(conf)[seen],
                                                      noisy[[b for b, _ in chunk]][seen], steps, samples, generator)
            if not seen.all():
                draws[:, ~seen] = self._interpolated_windows(cut(fallback())[~seen], m[~seen], samples, generator)
            # A joint a window never sees is known to it only through the rest of the body; interpolation across
            # the whole gap, which sees the joint before and after the window, knows it better.
            unseen = ~m.any(axis=1)  # (N, J)
            if unseen[seen].any() and self.runs("unseen-joint-interpolation"):
                across = self._interpolated_windows(cut(fallback()), m, samples, generator)
                draws = np.where(unseen[None, :, None, :, None], across, draws)
            for j, (b, s) in enumerate(chunk):
                total[:, b, s:s + window] += draws[:, j] * ramp[None, :, None, None]
        total /= weight[None, None, :, None, None]
        return total[:, :, pad:]

    def _interpolated_windows(self, fallback, mask, samples, generator) -> np.ndarray:
        """(N, W, J, 3) interpolated windows -> samples (S, N, W, J, 3) whose mean is the interpolation."""
        if samples == 1:
            return fallback[None].copy()
        scale = self.residual_scale(mask, np.zeros(mask.shape, np.float32)).numpy()
        noise = torch.randn((samples,) + fallback.shape, generator=generator).numpy()
        noise -= noise.mean(axis=0, keepdims=True)
        return (fallback[None] + scale[None] * noise).astype(np.float32)


def _gap_reach(mask: np.ndarray, frame: int, backward: bool) -> int:
    """(T, J) mask: how many frames from ``frame`` (backward or forward) the gaps of the joints missing there reach
    to their next observation (bounded by ``MAX_GAP_REACH``), so a segment's context holds those gaps whole."""
    missing = ~mask[frame]
    if not missing.any():
        return 0
    track = mask[max(0, frame - MAX_GAP_REACH):frame + 1][::-1] if backward else mask[frame:frame + MAX_GAP_REACH + 1]
    seen = track[:, missing]
    first = np.where(seen.any(axis=0), seen.argmax(axis=0), len(track))
    return int(first.max()) + 1


def _spread(draws: np.ndarray) -> np.ndarray:
    """(S, B, T, J, 3) samples -> (B, T, J) their spread in mm, one sample at a time (no second copy of them)."""
    mean = draws.mean(axis=0)
    total = np.zeros(mean.shape[:-1], np.float64)
    for sample in draws:
        total += ((sample - mean) ** 2).sum(axis=-1)
    return np.sqrt(total / len(draws)).astype(np.float32)


def upsample(values: np.ndarray, mask: np.ndarray, confidence: np.ndarray, factor: int):
    """(T, J, 3) -> ((T - 1) * factor + 1, J, 3): frame i lands on frame i * factor, the frames between two
    observations of a joint interpolate them (marked observed, with the lower confidence), others are missing."""
    frames = (len(values) - 1) * factor + 1
    sparse = np.full((frames,) + values.shape[1:], np.nan, np.float32)
    sparse_mask = np.zeros((frames, mask.shape[1]), bool)
    sparse_conf = np.zeros((frames, mask.shape[1]), np.float32)
    sparse[::factor], sparse_mask[::factor], sparse_conf[::factor] = values, mask, confidence
    return bridge_short_gaps(sparse, sparse_mask, sparse_conf, max_gap=factor)


def bridge_short_gaps(values: np.ndarray, mask: np.ndarray, confidence: np.ndarray, max_gap: int, hold_ends: int = 0):
    """Fill each gap of (T, J) whose observations on both sides are at most ``max_gap`` frames apart by linear
    interpolation, and each entry of a gap at the sequence's ends at most ``hold_ends`` frames from its one
    observation by holding it; both are marked observed with the lower confidence of the observations they
    come from. Returns new (values, mask, confidence)."""
    frames = len(mask)
    index = np.arange(frames)[:, None]
    before = np.maximum.accumulate(np.where(mask, index, -frames), axis=0)
    after = np.flip(np.minimum.accumulate(np.flip(np.where(mask, index, 2 * frames), axis=0), axis=0), axis=0)
    has_before, has_after = before >= 0, after < frames
    inside = ~mask & has_before & has_after & (after - before <= max_gap)
    ends = ~mask & (has_before ^ has_after) & (np.where(has_before, index - before, after - index) <= hold_ends)
    if not (inside | ends).any():
        return values, mask, confidence
    lo = np.where(has_before, before, after).clip(0, frames - 1)
    hi = np.where(has_after, after, before).clip(0, frames - 1)
    w = ((index - lo) / np.maximum(hi - lo, 1)).clip(0, 1)[..., None]
    joints = np.arange(mask.shape[1])[None, :]
    filled = (1 - w) * np.nan_to_num(values[lo, joints]) + w * np.nan_to_num(values[hi, joints])
    bridged = inside | ends
    values = np.where(bridged[..., None], filled, values).astype(np.float32)
    confidence = np.where(bridged, np.minimum(confidence[lo, joints], confidence[hi, joints]), confidence).astype(np.float32)
    return values, mask | bridged, confidence
