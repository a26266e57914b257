"""The training loop every diffusion model shares: AdamW with warm-up and cosine decay, gradient
clipping, an EMA copy of the weights, checkpoints in safetensors, ``--resume``, and data
parallelism under ``torchrun`` (gloo on CPU, NCCL on GPU; rank 0 writes)."""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import os
import time
import warnings
from pathlib import Path
from typing import Callable, Literal

import numpy as np
import torch
import torch.distributed as dist
from pydantic import BaseModel, Field, NonNegativeFloat, PositiveFloat, PositiveInt

from posefix.hub import load_state, save_state
from posefix.train.progress import TrainingProgress

# (network to call, numpy rng for batches, torch generator for noise) -> scalar loss
LossFn = Callable[[torch.nn.Module, np.random.Generator, torch.Generator], torch.Tensor]


class LoopConfig(BaseModel):
    """What every training run is configured with; each model's training config adds its own fields."""

    data: str | None = Field(None, description="the data set's folder (default: CMU-Mocap in ../shared/data/cmu_mocap, "
                             "Human3.6M in ./data/h36m; posefix.io.dataset.find_root)")
    skeleton: str = Field("cmu25", description="the skeleton to train for; it picks the data set (cmu25: CMU-Mocap, "
                          "h36m22 / h36m17: Human3.6M)")
    out: str = "runs/model"
    iterations: PositiveInt = 4000
    batch_size: PositiveInt = 32
    lr: PositiveFloat = 1e-3
    weight_decay: NonNegativeFloat = 0.01
    warmup: PositiveInt = 300
    ema: float = Field(0.999, ge=0, lt=1)
    stride: PositiveInt = 2
    phases: list[float] = [0.0, 0.2, 0.4, 0.6, 0.8]
    mirror: bool = True
    seed: int = 0
    device: str = "cpu"
    checkpoint_every: PositiveInt = 500
    log_every: PositiveInt = 50
    threads: PositiveInt | None = None
    precision: Literal["float32", "bfloat16"] = Field("float32", description="arithmetic of the forward pass in training "
                                                      "(autocast; the weights and their updates stay float32): bfloat16 "
                                                      "halves a step on CPUs with AMX or AVX512-BF16 and on GPUs; where the "
                                                      "hardware has no bfloat16 arithmetic the run falls back to float32 "
                                                      "(forward_precision)")


@functools.cache
def native_bfloat16(device_type: str) -> bool:
    """Whether the hardware computes bfloat16 matrix products itself (CPU: AVX512-BF16 or AMX, through oneDNN)."""
    if device_type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def forward_precision(settings: LoopConfig) -> str:
    """The precision a run's forward pass uses: bfloat16 only where the hardware has it. Emulated, a bfloat16 matrix
    product on an AVX2-only CPU is about 60 times slower than float32, which would stretch an hour's recipe into days."""
    if settings.precision == "bfloat16" and not native_bfloat16(torch.device(settings.device).type):
        return "float32"
    return settings.precision


def precision_record(settings: LoopConfig) -> dict:
    """The precision fields of a run's training record: what ran, and what was asked for where that differs."""
    used = forward_precision(settings)
    return {"precision": used} | ({"precision_requested": settings.precision} if used != settings.precision else {})


def distributed() -> tuple[int, int]:
    """(rank, world size); joins the process group when launched by torchrun."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() and os.environ.get("POSEFIX_BACKEND") != "gloo" else "gloo"
        dist.init_process_group(backend)
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def training_device(name: str, rank: int) -> torch.device:
    return torch.device(name if name != "cuda" else f"cuda:{rank % max(torch.cuda.device_count(), 1)}")


def fit(network: torch.nn.Module, loss_fn: LossFn, settings: LoopConfig, out: Path, *, resume: bool = False,
        progress: bool = True, rank: int = 0, world: int = 1, started: float | None = None) -> tuple[torch.nn.Module, float]:
    """Train ``network`` in place; returns its EMA copy and the wall time in seconds (a resumed run
    counts the time before the resume too)."""
    started = time.time() if started is None else started
    network.train()
    ema = copy.deepcopy(network).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    optimizer = torch.optim.AdamW(network.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    generator = torch.Generator().manual_seed(settings.seed * 1000 + rank)
    start_step = 0
    checkpoint = out / "checkpoint.safetensors"
    if resume and checkpoint.is_file():
        tensors, meta = load_state(checkpoint)
        network.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        ema.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
        optimizer.load_state_dict(_optimizer_state(tensors, meta["optimizer"]))
        start_step = meta["step"]
        started -= meta.get("elapsed_s", 0.0)
    rng = np.random.default_rng([settings.seed, rank, start_step])
    model = torch.nn.parallel.DistributedDataParallel(network) if world > 1 else network
    out.mkdir(parents=True, exist_ok=True)
    precision = forward_precision(settings)
    if precision != settings.precision and rank == 0:
        hardware = "CPU" if torch.device(settings.device).type == "cpu" else "GPU"
        warnings.warn(f"{settings.precision} was asked for, but this {hardware} has no {settings.precision} arithmetic "
                      f"(emulated, it is tens of times slower): training in {precision}. The run's record says so.",
                      stacklevel=2)
    bar = TrainingProgress(settings.iterations, start_step, progress and rank == 0)
    running = None
    for step in range(start_step, settings.iterations):
        warm = min(1.0, (step + 1) / settings.warmup)
        lr = settings.lr * warm * 0.5 * (1 + math.cos(math.pi * step / settings.iterations))
        for group in optimizer.param_groups:
            group["lr"] = lr
        with torch.autocast(torch.device(settings.device).type, dtype=torch.bfloat16, enabled=precision == "bfloat16"):
            loss = loss_fn(model, rng, generator)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(network.parameters(), 1.0)
        optimizer.step()
        update_average(ema, network, settings.ema, step)
        running = loss.item() if running is None else 0.98 * running + 0.02 * loss.item()
        if rank == 0:
            bar.update(1, loss=running)
            if (step + 1) % settings.log_every == 0:
                with open(out / "train.log", "a") as log:
                    log.write(json.dumps({"step": step + 1, "loss": running, "lr": lr, "elapsed_s": time.time() - started}) + "\n")
            if (step + 1) % settings.checkpoint_every == 0 or step + 1 == settings.iterations:
                _save_checkpoint(checkpoint, network, ema, optimizer, step + 1, time.time() - started)
    bar.close()
    if world > 1:
        # Every process records a digest of its weights: data parallelism must keep them identical.
        (out / f"rank{rank}.sha256").write_text(digest(network) + "\n")
    return ema, time.time() - started


@torch.no_grad()
def update_average(average: torch.nn.Module, network: torch.nn.Module, decay: float, step: int) -> None:
    """One step of the weights' moving average; the decay ramps up from 0.1 so early weights fade fast."""
    decay = min(decay, (1 + step) / (10 + step))
    for a, p in zip(average.parameters(), network.parameters()):
        a.lerp_(p, 1 - decay)


def digest(network: torch.nn.Module) -> str:
    value = hashlib.sha256()
    for name, tensor in sorted(network.state_dict().items()):
        value.update(name.encode())
        value.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return value.hexdigest()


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
