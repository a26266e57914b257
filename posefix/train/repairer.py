"""Train a Repairer on the train split of the data set its skeleton comes from (25 fps, 50-frame windows by default).

Single process, or data-parallel under ``torchrun`` (gloo on CPU, NCCL on GPU):
every process draws its own batches, gradients are averaged, rank 0 writes.
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, field_validator

from posefix.baselines import interpolation_span
from posefix.diffusion import CosineSchedule, NetworkConfig
from posefix.diffusion.networks import grow_depth, resize_frames
from posefix.errors import PosefixInputError
from posefix.io.dataset import dataset_of, find_root
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig
from posefix.rigid import RigidLengths, find_rigid_lengths
from posefix.train.loop import LoopConfig, distributed, fit, precision_record, training_device
from posefix.train.windows import (TRAIN_PATTERNS, augment, balanced_weights, check_train_patterns, occluded_limbs, repair_batch,
                                   training_windows)


class TrainConfig(LoopConfig):
    out: str = "runs/repairer"
    iterations: PositiveInt = 12000
    network: str = "mixer"
    width: int = 256
    depth: int | None = Field(None, description="residual layers (default 8; with init, the init's depth; more than "
                              "the init's adds layers that start as identity maps)")
    heads: int = 4
    window: int = 50
    max_rotation_deg: float = 0.0
    speeds: list[PositiveFloat] = Field([1.0], min_length=1, description="playback speeds of the training motion (augmentation; "
                                        "posefix.train.windows.training_windows)")
    held_out: list[str] = Field([], description="train-split files left out of training (e.g. walking/walking_5), "
                                "to validate on motion the model has not fitted")
    future_frames: int = Field(0, description="frames at the end of each window that are always missing (TCD's short-term block)")
    future_decay: float | None = Field(None, description="first guess of the future frames: damped velocity with this decay")
    edge_decay: float | None = Field(None, gt=0, le=1, description="first guess of the gaps at a window's ends: damped "
                                     "velocity with this decay (None: hold the edge observation)")
    init: str | None = Field(None, description="start from this Repairer's weights (name or folder) instead of at random")
    balance_actions: bool = Field(False, description="draw windows so that every action of the train split is equally likely")
    rigid_guess: bool = Field(False, description="move the first guess of the missing joints onto the rigid lengths "
                              "(posefix.rigid.guess_on_rigid_lengths), in training and in the trained model")
    end_weight: NonNegativeFloat = Field(0.0, description="extra loss weight on the last frames (halving per frame back from the "
                              "end): a forecaster reads those most, and they have no later observation to go by")
    velocity_weight: NonNegativeFloat = Field(0.0, description="loss weight on the error of the last frame's velocity (last minus "
                                              "second-last frame) where either is missing: a forecaster carries it forward")
    min_step: int = Field(0, ge=0, le=49, description="draw training steps from min_step to the noisiest only: a few-step "
                                     "sampler calls the network first at the noisiest step, where its estimate is decided")
    patterns: tuple[str, ...] = Field(TRAIN_PATTERNS, description="corruptions drawn per window (repeat one to draw it "
                                      "more often); random-joints draws its rate from 0.05-0.7")

    @field_validator("patterns")
    @classmethod
    def _known_patterns(cls, value):
        return check_train_patterns(value)


def estimate_normalisation(windows: np.ndarray, rng: np.random.Generator, skeleton: str, count: int = 3000,
                           future_frames: int = 0, future_decay: float | None = None,
                           edge_decay: float | None = None, rigid: RigidLengths | None = None,
                           patterns=TRAIN_PATTERNS) -> Normalisation:
    """Mean pose, position scale, and the RMS correction to the guess by distance to the nearest observation."""
    mean_pose = windows.mean(axis=(0, 1))
    position_scale = float(np.sqrt(((windows - mean_pose) ** 2).mean()))
    pick = windows[rng.choice(len(windows), size=min(count, len(windows)), replace=True)]
    batch = repair_batch(pick, rng, skeleton, future_frames=future_frames, future_decay=future_decay, edge_decay=edge_decay,
                         rigid=rigid, patterns=patterns)
    squared = ((batch.clean - batch.guess) ** 2).mean(axis=-1)  # per coordinate, (B, T, J)
    span = interpolation_span(batch.mask)
    noisy = batch.confidence < 1
    clean_window = ~(noisy & batch.mask).any(axis=(1, 2))[:, None, None]
    table = []
    for g in range(windows.shape[1] + 1):
        chosen = squared[(span == g) & clean_window]
        table.append(float(np.sqrt(chosen.mean())) if chosen.size >= 50 else (table[-1] if table else 1.0))
    # Observed entries: the noise of noisy observations sets the scale (clean ones have no correction).
    table[0] = float(np.sqrt(squared[batch.mask & noisy].mean())) if (batch.mask & noisy).any() else 1.0
    # A longer span never needs a smaller correction: keep the table monotone (and at least 1 mm).
    table[1:] = np.maximum.accumulate(np.maximum(table[1:], 1.0)).tolist()
    return Normalisation(mean_pose=mean_pose.tolist(), position_scale=position_scale, residual_scale_by_span=table)


def frame_weights(frames: int, end_weight: float) -> torch.Tensor:
    """(T,) loss weight per frame: 1, plus ``end_weight`` on the last frame, halving per frame before it."""
    back = torch.arange(frames - 1, -1, -1, dtype=torch.float32)
    return 1.0 + end_weight * 0.5**back


def loss_on_batch(model: Repairer, network, batch, schedule: CosineSchedule, generator: torch.Generator, device,
                  end_weight: float = 0.0, min_step: int = 0, velocity_weight: float = 0.0) -> torch.Tensor:
    """x0-space MSE of the correction at a step drawn from ``min_step`` to the noisiest, weighted by clamp(SNR, 1, 5)
    and per frame (``frame_weights``); missing and observed entries are averaged separately so that noisy windows
    do not drown the occluded ones. ``velocity_weight`` adds the squared error of the last frame's velocity in the repaired
    sequence (exact observations kept), in units of the larger correction scale of the two frames, over the joints
    missing in either of them."""
    clean = torch.from_numpy(batch.clean).to(device)
    guess = torch.from_numpy(batch.guess).to(device)
    mask = torch.from_numpy(batch.mask.astype(np.float32)).to(device)
    confidence = torch.from_numpy(batch.confidence).to(device)
    scale = model.residual_scale(batch.mask, batch.confidence).to(device)
    target = (clean - guess) / scale
    b = len(clean)
    t = torch.randint(min_step, schedule.num_steps, (b,), generator=generator).to(device)
    noise = torch.randn(target.shape, generator=generator).to(device)
    x_t = schedule.add_noise(target, noise, t)
    a, s = schedule.signal_and_noise(t)
    x0 = model.predict_clean(x_t, t, guess, mask, confidence, network=network)
    weight = (a**2 / s**2).clamp(1.0, 5.0).view(-1, 1, 1)
    squared = weight * ((x0 - target) ** 2).mean(dim=-1)  # (B, T, J)
    per_frame = frame_weights(clean.shape[1], end_weight).to(device).view(1, -1, 1)
    missing = (1.0 - mask) * per_frame
    seen = mask * per_frame
    loss = (squared * missing).sum() / missing.sum().clamp(min=1) + (squared * seen).sum() / seen.sum().clamp(min=1)
    if velocity_weight:
        # Exact observations are kept as they are: their error in the repaired sequence is zero.
        exact = (mask * (confidence >= 1)).unsqueeze(-1)
        error = (x0 - target) * scale * (1 - exact)  # mm
        ends = torch.maximum(scale[:, -1], scale[:, -2])  # the missing frame's scale where one of the two is observed
        velocity = ((error[:, -1] - error[:, -2]) / ends) ** 2  # (B, J, 3)
        either = 1.0 - mask[:, -1] * mask[:, -2]
        loss = loss + velocity_weight * (weight[:, 0] * velocity.mean(dim=-1) * either).sum() / either.sum().clamp(min=1)
    return loss


def train_repairer(config: TrainConfig, *, resume: bool = False, progress: bool = True) -> Path:
    rank, world = distributed()
    if config.threads:
        torch.set_num_threads(config.threads)
    device = training_device(config.device, rank)
    out = Path(config.out)
    root = find_root(config.data, config.skeleton, "train")
    torch.manual_seed(config.seed)  # identical initial weights on every rank
    started = time.time()
    source = Repairer.from_pretrained(config.init) if config.init else None
    if source is not None and config.depth is not None and config.depth < source.config.network.depth:
        raise PosefixInputError(f"--depth {config.depth} is less than the {source.config.network.depth} layers of "
                                f"{config.init}: a network can be grown from trained weights, not cut")

    windows, actions = training_windows(root, length=config.window, stride=config.stride, phases=config.phases,
                                        speeds=config.speeds, held_out=config.held_out, with_actions=True,
                                        skeleton=config.skeleton)
    weights = balanced_weights(actions) if config.balance_actions else None
    rigid = find_rigid_lengths(windows[::7])
    guess_rigid = rigid if config.rigid_guess else None
    net_config = NetworkConfig(kind=config.network, frames=config.window, joints=windows.shape[2], width=config.width,
                               depth=config.depth or 8, heads=config.heads)
    initial, sampler, norm = None, {}, None
    if source is not None:
        # Start from trained weights (a Repairer of another window length keeps everything but its frame table;
        # a larger depth adds layers that start as identity maps), and keep the sampler they were tuned for.
        depth = config.depth or source.config.network.depth
        net_config = source.config.network.model_copy(update={"frames": config.window, "depth": depth})
        initial = source.network.state_dict()
        if net_config.kind == "frames":
            initial = resize_frames(initial, config.window)
        sampler = dict(default_steps=source.config.default_steps, default_samples=source.config.default_samples)
        if source.config.window == config.window:
            # The weights predict corrections in the source's units: keep its scales even when the corruptions change.
            norm = source.config.normalisation
    # Steps an earlier training drew stay learned; the sampler choice is then limited to what was trained.
    trained_from = config.min_step if source is None else min(config.min_step, source.config.trained_from_step)
    if config.min_step and sampler.get("default_steps", 1) > 1:
        sampler["default_steps"] = 1
    if norm is None:
        norm = estimate_normalisation(windows, np.random.default_rng(config.seed), config.skeleton, future_frames=config.future_frames,
                                      future_decay=config.future_decay, edge_decay=config.edge_decay, rigid=guess_rigid,
                                      patterns=config.patterns)
    model = Repairer(RepairerConfig(skeleton=config.skeleton, window=config.window, future_frames=config.future_frames, future_decay=config.future_decay,
                                    edge_decay=config.edge_decay,
                                    network=net_config, normalisation=norm, rigid=rigid, rigid_guess=config.rigid_guess,
                                    occluded_limbs=occluded_limbs(config.patterns), trained_from_step=trained_from,
                                    **sampler))
    if initial is not None:
        grow_depth(model.network, initial)
    network = model.network.to(device)
    model._mean_pose = model._mean_pose.to(device)
    schedule = CosineSchedule(model.config.diffusion_steps, model.config.schedule_offset, model.config.max_beta)

    def loss_fn(net, rng, generator):
        index = rng.integers(0, len(windows), config.batch_size) if weights is None else rng.choice(len(windows), config.batch_size, p=weights)
        pick = windows[index]
        batch = repair_batch(augment(pick, rng, config.skeleton, config.mirror, config.max_rotation_deg), rng, config.skeleton,
                             future_frames=config.future_frames, future_decay=config.future_decay,
                             edge_decay=config.edge_decay, rigid=guess_rigid, patterns=config.patterns)
        return loss_on_batch(model, net, batch, schedule, generator, device, end_weight=config.end_weight,
                             min_step=config.min_step, velocity_weight=config.velocity_weight)

    out.mkdir(parents=True, exist_ok=True)
    if rank == 0:
        (out / "train_config.json").write_text(config.model_dump_json(indent=1))
        (out / "model_config.json").write_text(model.config.model_dump_json(indent=1))
    ema, elapsed = fit(network, loss_fn, config, out, resume=resume, progress=progress, rank=rank, world=world, started=started)
    if rank == 0:
        model.network = ema.cpu()
        model._mean_pose = model._mean_pose.cpu()
        model.config = model.config.model_copy(update={"training": {
            "data": f"{dataset_of(config.skeleton).title} train split (25 fps, {config.skeleton})",
            "iterations": config.iterations, "batch_size": config.batch_size * world, "processes": world,
            "wall_time_s": round(elapsed, 1), "machine": f"{platform.machine()}, {torch.get_num_threads()} threads, {device}",
            "seed": config.seed, **precision_record(config), "initialised_from": config.init, "end_weight": config.end_weight,
            "velocity_weight": config.velocity_weight,
            "min_step": config.min_step, "patterns": list(config.patterns), "speeds": list(config.speeds),
            "held_out": list(config.held_out),
        }})
        model.save_pretrained(out / "final")
    if world > 1:
        dist.barrier()
    return out / "final"
