"""Train a Repairer on the CMU train split (protocol P1: 25 fps, cmu25, 50-frame windows).

Single process, or data-parallel under ``torchrun`` (gloo on CPU, NCCL on GPU):
every process draws its own batches, gradients are averaged, rank 0 writes.
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from pydantic import BaseModel, Field

from posefix.diffusion import CosineSchedule, NetworkConfig
from posefix.hub import load_state, save_state
from posefix.io.dataset import find_data_root
from posefix.baselines import interpolation_span
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig
from posefix.train.progress import TrainingProgress
from posefix.train.windows import augment, repair_batch, training_windows


class TrainConfig(BaseModel):
    data: str | None = Field(None, description="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)")
    out: str = "runs/repairer"
    iterations: int = 12000
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.01
    warmup: int = 300
    ema: float = 0.999
    network: str = "mixer"
    width: int = 256
    depth: int = 8
    heads: int = 4
    window: int = 50
    stride: int = 2
    phases: list[float] = [0.0, 0.2, 0.4, 0.6, 0.8]
    mirror: bool = True
    max_rotation_deg: float = 0.0
    seed: int = 0
    device: str = "cpu"
    checkpoint_every: int = 500
    log_every: int = 50
    threads: int | None = None


def _distributed() -> tuple[int, int]:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() and os.environ.get("POSEFIX_BACKEND") != "gloo" else "gloo"
        dist.init_process_group(backend)
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def estimate_normalisation(windows: np.ndarray, rng: np.random.Generator, skeleton: str, count: int = 3000) -> Normalisation:
    """Mean pose, position scale, and the RMS correction to the guess by distance to the nearest observation."""
    mean_pose = windows.mean(axis=(0, 1))
    position_scale = float(np.sqrt(((windows - mean_pose) ** 2).mean()))
    pick = windows[rng.choice(len(windows), size=min(count, len(windows)), replace=True)]
    batch = repair_batch(pick, rng, skeleton)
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


def loss_on_batch(model: Repairer, network, batch, schedule: CosineSchedule, generator: torch.Generator, device) -> torch.Tensor:
    """x0-space MSE of the correction, weighted by clamp(SNR, 1, 5); missing and observed
    entries are averaged separately so that noisy windows do not drown the occluded ones."""
    clean = torch.from_numpy(batch.clean).to(device)
    guess = torch.from_numpy(batch.guess).to(device)
    mask = torch.from_numpy(batch.mask.astype(np.float32)).to(device)
    confidence = torch.from_numpy(batch.confidence).to(device)
    target = (clean - guess) / model.residual_scale(batch.mask, batch.confidence).to(device)
    b = len(clean)
    t = torch.randint(0, schedule.num_steps, (b,), generator=generator).to(device)
    noise = torch.randn(target.shape, generator=generator).to(device)
    x_t = schedule.add_noise(target, noise, t)
    a, s = schedule.signal_and_noise(t)
    v = network(model.network_inputs(x_t, guess, mask, confidence), t)
    shape = (-1, 1, 1, 1)
    x0 = a.view(shape) * x_t - s.view(shape) * v
    weight = (a**2 / s**2).clamp(1.0, 5.0).view(-1, 1, 1)
    squared = weight * ((x0 - target) ** 2).mean(dim=-1)  # (B, T, J)
    missing = 1.0 - mask
    return (squared * missing).sum() / missing.sum().clamp(min=1) + (squared * mask).sum() / mask.sum().clamp(min=1)


def train_repairer(config: TrainConfig, *, resume: bool = False, progress: bool = True) -> Path:
    rank, world = _distributed()
    if config.threads:
        torch.set_num_threads(config.threads)
    device = torch.device(config.device if config.device != "cuda" else f"cuda:{rank % max(torch.cuda.device_count(), 1)}")
    out = Path(config.out)
    root = find_data_root(config.data)
    rng = np.random.default_rng([config.seed, rank])
    torch.manual_seed(config.seed)  # identical initial weights on every rank
    started = time.time()

    windows = training_windows(root, length=config.window, stride=config.stride, phases=config.phases)
    norm = estimate_normalisation(windows, np.random.default_rng(config.seed), "cmu25")
    net_config = NetworkConfig(kind=config.network, frames=config.window, joints=windows.shape[2], width=config.width,
                               depth=config.depth, heads=config.heads)
    model = Repairer(RepairerConfig(window=config.window, network=net_config, normalisation=norm))
    network = model.network.to(device)
    model._mean_pose = model._mean_pose.to(device)
    network.train()
    ema = copy.deepcopy(network).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    optimizer = torch.optim.AdamW(network.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = CosineSchedule(model.config.diffusion_steps, model.config.schedule_offset, model.config.max_beta)
    generator = torch.Generator().manual_seed(config.seed * 1000 + rank)
    start_step = 0
    checkpoint = out / "checkpoint.safetensors"
    if resume and checkpoint.is_file():
        tensors, meta = load_state(checkpoint)
        network.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        ema.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
        optimizer.load_state_dict(_optimizer_state(tensors, meta["optimizer"]))
        start_step = meta["step"]
        started -= meta.get("elapsed_s", 0.0)  # wall time counts the run before the resume too
        rng = np.random.default_rng([config.seed, rank, start_step])
    if world > 1:
        ddp = torch.nn.parallel.DistributedDataParallel(network)
    else:
        ddp = network
    log_path = out / "train.log"
    out.mkdir(parents=True, exist_ok=True)
    if rank == 0:
        (out / "train_config.json").write_text(config.model_dump_json(indent=1))
        (out / "model_config.json").write_text(model.config.model_dump_json(indent=1))
    bar = TrainingProgress(config.iterations, start_step, progress and rank == 0)
    running = None
    for step in range(start_step, config.iterations):
        lr = config.lr * min(1.0, (step + 1) / config.warmup) * 0.5 * (1 + math.cos(math.pi * step / config.iterations))
        for group in optimizer.param_groups:
            group["lr"] = lr
        pick = windows[rng.integers(0, len(windows), config.batch_size)]
        batch = repair_batch(augment(pick, rng, "cmu25", config.mirror, config.max_rotation_deg), rng, "cmu25")
        loss = loss_on_batch(model, ddp, batch, schedule, generator, device)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(network.parameters(), 1.0)
        optimizer.step()
        with torch.no_grad():
            decay = min(config.ema, (1 + step) / (10 + step))
            for e, p in zip(ema.parameters(), network.parameters()):
                e.lerp_(p, 1 - decay)
        running = loss.item() if running is None else 0.98 * running + 0.02 * loss.item()
        if rank == 0:
            bar.update(1, loss=running)
            if (step + 1) % config.log_every == 0:
                with open(log_path, "a") as log:
                    log.write(json.dumps({"step": step + 1, "loss": running, "lr": lr, "elapsed_s": time.time() - started}) + "\n")
            if (step + 1) % config.checkpoint_every == 0 or step + 1 == config.iterations:
                _save_checkpoint(checkpoint, network, ema, optimizer, step + 1, time.time() - started)
    bar.close()
    if world > 1:
        # Every process records a digest of its weights: data parallelism must keep them identical.
        (out / f"rank{rank}.sha256").write_text(_digest(network) + "\n")
    if rank == 0:
        model.network = ema.cpu()
        model._mean_pose = model._mean_pose.cpu()
        model.config = model.config.model_copy(update={"training": {
            "data": "CMU-Mocap train split (protocol P1: 25 fps, cmu25)",
            "iterations": config.iterations, "batch_size": config.batch_size * world, "processes": world,
            "wall_time_s": round(time.time() - started, 1), "machine": f"{platform.machine()}, {torch.get_num_threads()} threads, {device}",
            "seed": config.seed,
        }})
        model.save_pretrained(out / "final")
    if world > 1:
        dist.barrier()
    return out / "final"


def _digest(network) -> str:
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in sorted(network.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def _save_checkpoint(path: Path, network, ema, optimizer, step: int, elapsed_s: float) -> None:
    tensors = {f"net.{k}": v for k, v in network.state_dict().items()}
    tensors.update({f"ema.{k}": v for k, v in ema.state_dict().items()})
    state = optimizer.state_dict()
    layout = {"param_groups": state["param_groups"], "state": {}}
    for index, values in state["state"].items():
        layout["state"][str(index)] = {}
        for name, value in values.items():
            if torch.is_tensor(value):
                tensors[f"opt.{index}.{name}"] = value
                layout["state"][str(index)][name] = "tensor"
            else:
                layout["state"][str(index)][name] = value
    save_state(path, tensors, {"step": step, "elapsed_s": elapsed_s, "optimizer": layout})


def _optimizer_state(tensors: dict, layout: dict) -> dict:
    state = {}
    for index, values in layout["state"].items():
        state[int(index)] = {name: tensors[f"opt.{index}.{name}"] if kind == "tensor" else kind for name, kind in values.items()}
    return {"state": state, "param_groups": layout["param_groups"]}
