"""Train a Refiner (or TCD's long-term block) on P1 windows of the train split: 50 observed + 25 future.

Each window's observation is clean, or corrupted by a training pattern and
filled by interpolation (what a repair stage hands on, imperfectly); its
forecast comes from a source drawn from the family (posefix.train.forecasts).
The network starts from trained weights: a Repairer's (the inputs mean the
same; the frame table is extended to the longer window) or, to fine-tune for
one predictor, a Refiner's.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from pydantic import Field, PositiveFloat, PositiveInt

from posefix.baselines import interpolate_missing
from posefix.diffusion.networks import resize_frames
from posefix.errors import PosefixInputError
from posefix.hub import CONFIG, available
from posefix.io.dataset import dataset_of, find_root
from posefix.models.refiner import Refiner, RefinerConfig, RefinerNormalisation
from posefix.models.repairer import Repairer
from posefix.train.forecasts import GENERIC, draw_forecasts, forecast_sources
from posefix.train.loop import LoopConfig, distributed, fit, training_device
from posefix.train.windows import augment, draw_corruption, training_windows

OBSERVED, FUTURE = 50, 25


class TrainRefinerConfig(LoopConfig):
    out: str = "runs/refiner"
    forecasts: list[str] = Field(list(GENERIC), description="forecast sources (posefix.train.forecasts.FAMILY, 'mlp')")
    predictor: str | None = Field(None, description="fine-tune on this predictor's forecasts alone (name or MODULE:FACTORY)")
    init: str = Field("cmu25-repairer", description="weights to start from: a Repairer or a Refiner (name or folder)")
    iterations: PositiveInt = 4000
    lr: PositiveFloat = 5e-4
    corrupted_fraction: float = Field(0.5, description="share of windows whose observation is corrupted then interpolated")
    strengths: list[float] = Field([0.5, 0.7, 0.85, 1.0], description="default strengths to choose from, on train windows "
                                   "after training (empty: keep the default)")
    strength_windows: int = Field(192, description="train windows the strength search uses")
    held_out: list[str] = Field([], description="train-split files left out of training (e.g. walking/walking_5), for "
                                "a data set without a validation split to fit the horizon blend on")


def _sources(config: TrainRefinerConfig) -> dict:
    if config.predictor:
        return forecast_sources([config.predictor], config.skeleton)
    return forecast_sources(config.forecasts, config.skeleton)


def _init_kind(init: str) -> str:
    folder = Path(init)
    if (folder / CONFIG).is_file():
        return json.loads((folder / CONFIG).read_text()).get("kind", "?")
    for entry in available():
        if init in (entry["name"], entry["skeleton"]) and entry["kind"] in ("refiner", "repairer"):
            return entry["kind"]
    raise PosefixInputError(f"--init {init!r}: not a model folder nor a shipped Repairer or Refiner")


def observations(clean: np.ndarray, rng: np.random.Generator, fraction: float, skeleton: str = "cmu25") -> np.ndarray:
    """Clean observations, a ``fraction`` of them corrupted and filled by interpolation."""
    out = clean.copy()
    for i in np.flatnonzero(rng.random(len(clean)) < fraction):
        corrupted = draw_corruption(clean[i], rng, skeleton)
        if corrupted.mask.any():
            out[i] = interpolate_missing(corrupted.positions, corrupted.mask)
    return out.astype(np.float32)


def estimate_normalisation(windows: np.ndarray, rng: np.random.Generator, sources, fraction: float, count: int = 2000,
                           skeleton: str = "cmu25"):
    mean_pose = windows.mean(axis=(0, 1))
    position_scale = float(np.sqrt(((windows - mean_pose) ** 2).mean()))
    pick = windows[rng.choice(len(windows), size=min(count, len(windows)), replace=False)]
    obs = observations(pick[:, :OBSERVED], rng, fraction, skeleton)
    # Per source, the RMS error at each future frame; the table is their geometric mean, so that
    # neither the worst source (whose corrections would be huge) nor the best (tiny) sets the scale.
    rms = [np.sqrt(((pick[:, OBSERVED:] - forecast(obs, pick[:, OBSERVED:], rng)) ** 2).mean(axis=(0, 2, 3)))
           for forecast in sources.values()]
    typical = np.exp(np.log(np.maximum(np.stack(rms), 1.0)).mean(axis=0))
    table = np.maximum.accumulate(typical)  # a later frame never needs a smaller correction
    return RefinerNormalisation(mean_pose=mean_pose.tolist(), position_scale=position_scale,
                                residual_scale_by_horizon=table.tolist())


def loss_on_batch(model: Refiner, network, clean, obs, forecast, generator, device) -> torch.Tensor:
    """x0-space MSE of the future frames' correction, weighted by clamp(SNR, 1, 5)."""
    obs_t, forecast_t = torch.from_numpy(obs).to(device), torch.from_numpy(forecast).to(device)
    guess, mask, confidence = model.window_condition(obs_t, forecast_t)
    scale = model._scale.to(device)
    target = torch.zeros_like(guess)
    target[:, OBSERVED:] = (torch.from_numpy(clean[:, OBSERVED:]).to(device) - forecast_t) / scale[:, OBSERVED:]
    t = torch.randint(0, model.schedule.num_steps, (len(obs),), generator=generator).to(device)
    noise = torch.randn(target.shape, generator=generator).to(device)
    x_t = model.schedule.add_noise(target, noise, t)
    x0 = model.predict_clean(x_t, t, guess, mask, confidence, network=network)
    a, s = model.schedule.signal_and_noise(t)
    weight = (a**2 / s**2).clamp(1.0, 5.0).view(-1, 1, 1, 1)
    return (weight * (x0 - target) ** 2)[:, OBSERVED:].mean()


def build_refiner(config: TrainRefinerConfig, windows: np.ndarray, sources) -> Refiner:
    kind = _init_kind(config.init)
    if kind == "refiner":
        # Fine-tuning keeps the network and the normalisation it was trained with.
        source = Refiner.from_pretrained(config.init)
        return Refiner(source.config.model_copy(update={"forecasts": list(sources), "training": {}}), source.network)
    source = Repairer.from_pretrained(config.init)
    net_config = source.config.network.model_copy(update={"frames": OBSERVED + FUTURE})
    state = source.network.state_dict()
    if net_config.kind == "frames":
        state = resize_frames(state, OBSERVED + FUTURE)
    norm = estimate_normalisation(windows, np.random.default_rng(config.seed), sources, config.corrupted_fraction,
                                  skeleton=config.skeleton)
    model = Refiner(RefinerConfig(skeleton=config.skeleton, network=net_config, normalisation=norm, forecasts=list(sources)))
    model.network.load_state_dict(state)
    return model


def choose_strength(model: Refiner, windows: np.ndarray, sources, strengths, rng: np.random.Generator,
                    count: int = 192) -> tuple[float, dict[float, float]]:
    """The strength with the lowest mean error of the refined forecasts over the future frames, on
    ``count`` training windows (never test ones) with their forecasts drawn from ``sources``."""
    pick = windows[rng.choice(len(windows), size=min(count, len(windows)), replace=False)]
    obs = observations(pick[:, :OBSERVED], rng, 0.0)
    errors = {}
    forecasts = {name: source(obs, pick[:, OBSERVED:], rng) for name, source in sources.items()}
    for strength in strengths:
        per_source = [np.linalg.norm(model.refine(obs, f, strength=strength, seed=0).positions - pick[:, OBSERVED:], axis=-1).mean()
                      for f in forecasts.values()]
        errors[strength] = float(np.mean(per_source))
    return min(errors, key=errors.get), errors


def train_refiner(config: TrainRefinerConfig, *, resume: bool = False, progress: bool = True) -> Path:
    rank, world = distributed()
    if config.threads:
        torch.set_num_threads(config.threads)
    device = training_device(config.device, rank)
    out = Path(config.out)
    torch.manual_seed(config.seed)
    started = time.time()
    windows = training_windows(find_root(config.data, config.skeleton, "train"), length=OBSERVED + FUTURE,
                               stride=config.stride, phases=config.phases, skeleton=config.skeleton,
                               held_out=config.held_out)
    sources = _sources(config)
    model = build_refiner(config, windows, sources)
    network = model.network.to(device)

    def loss_fn(net, rng, generator):
        clean = augment(windows[rng.integers(0, len(windows), config.batch_size)], rng, config.skeleton, config.mirror)
        obs = observations(clean[:, :OBSERVED], rng, config.corrupted_fraction, config.skeleton)
        forecast = draw_forecasts(obs, clean[:, OBSERVED:], rng, sources)
        return loss_on_batch(model, net, clean, obs, forecast, generator, device)

    out.mkdir(parents=True, exist_ok=True)
    if rank == 0:
        (out / "train_config.json").write_text(config.model_dump_json(indent=1))
    ema, elapsed = fit(network, loss_fn, config, out, resume=resume, progress=progress, rank=rank, world=world, started=started)
    if rank == 0:
        model.network = ema.cpu()
        model.config = model.config.model_copy(update={"training": {
            "data": f"{dataset_of(config.skeleton).title} train split (50 + 25 frames, 25 fps, {config.skeleton})",
            "forecasts": list(sources), "initialised_from": config.init,
            "iterations": config.iterations, "batch_size": config.batch_size * world, "processes": world,
            "wall_time_s": round(elapsed, 1), "machine": f"{platform.machine()}, {torch.get_num_threads()} threads, {device}",
            "seed": config.seed, "held_out": list(config.held_out),
        }})
        if config.strengths:
            best, errors = choose_strength(model, windows, sources, config.strengths, np.random.default_rng(config.seed + 1),
                                           count=config.strength_windows)
            model.config = model.config.model_copy(update={"default_strength": best})
            model.config.training["strength_search"] = {"mean_error_mm_on_train_windows": {str(k): round(v, 2) for k, v in errors.items()}}
        model.save_pretrained(out / "final")
    if world > 1:
        dist.barrier()
    return out / "final"
