"""Train the small DCT + MLP forecaster on clean windows of the train split (50 observed frames)."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import torch
from pydantic import BaseModel, Field, PositiveFloat, PositiveInt

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.io.dataset import dataset_of, find_root, windows as cut_windows
from posefix.models.forecaster import ForecasterConfig, train_forecaster
from posefix.train.progress import TrainingProgress
from posefix.train.windows import training_windows, validation_sequences

VALIDATION_HORIZON = 25  # the protocols' future frames: the step count is chosen on what the benchmark scores


class TrainForecasterConfig(BaseModel):
    data: str | None = Field(None, description="the data set's folder (posefix.io.dataset.find_root)")
    skeleton: str = Field("cmu25", description="the skeleton to train for; it picks the data set")
    out: str = "runs/forecaster"
    iterations: PositiveInt = 6000
    batch_size: PositiveInt = 64
    lr: PositiveFloat = 1e-3
    width: int = 256
    depth: int = 4
    future: PositiveInt = Field(25, description="frames the network forecasts at once; longer horizons feed the "
                                "forecast back (the step count is still chosen on 25 future frames)")
    stride: PositiveInt = Field(2, description="frames between training windows")
    all_starts: bool = Field(False, description="read each window at every start up to the next window's (stride of them)")
    phases: list[float] = [0.0, 0.2, 0.4, 0.6, 0.8]
    speeds: list[PositiveFloat] = Field([1.0], min_length=1, description="playback speeds of the training motion "
                                        "(augmentation: the same movements at other paces)")
    velocity_weight: float = Field(0.0, ge=0, description="weight of the frame-to-frame motion error in the loss")
    horizon_power: float = Field(0.0, ge=0, description="future frame h weighs h ** -horizon_power in the loss")
    ema: float = Field(0.0, ge=0, lt=1, description="decay of the weights' moving average the model keeps (0: none)")
    time_reversed: bool = Field(False, description="play each training window backward with probability 1/2")
    mirror_average: bool = Field(False, description="the model averages its forecast with that of the mirrored "
                                 "observation (an inference setting; the validation that chooses the step count uses it)")
    pose_input: bool = Field(False, description="the network reads the observed poses themselves, not their offsets "
                             "from the last frame (ForecasterConfig.pose_input)")
    held_out: list[str] = Field([], description="train-split files left out of training (e.g. walking/walking_5), so that "
                                "steps fitted after it on those files (a Refiner's blend and gate) see motion it has not fitted")
    check_every: int = Field(0, ge=0, description="score the weights on the validation split every this many steps and "
                             "keep the best (0: keep the last)")
    validation_stride: PositiveInt = Field(10, description="frames between the validation windows scored")
    seed: int = 0
    threads: int | None = None


def run(config: TrainForecasterConfig, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    started = time.time()
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    windows = training_windows(find_root(config.data, config.skeleton, "train"), length=50 + config.future + (config.stride - 1 if config.all_starts else 0),
                               stride=config.stride,
                               phases=config.phases, speeds=config.speeds, skeleton=config.skeleton, held_out=config.held_out)
    model_config = ForecasterConfig(skeleton=config.skeleton, width=config.width, depth=config.depth, future=config.future,
                                    mirror_average=config.mirror_average, pose_input=config.pose_input)
    validation, described, checks = None, None, []
    if config.check_every:
        found = validation_sequences(config.data, config.skeleton, model_config.fps, config.held_out)
        if found is None:
            raise PosefixInputError(f"{config.skeleton} has no validation split to choose the step count on; "
                                    "hold train files out (held_out) or set check_every to 0")
        sequences, described = found
        validation = cut_windows(sequences, model_config.observed + VALIDATION_HORIZON, config.validation_stride)
    log = open(out / "train.log", "a")
    bar = TrainingProgress(config.iterations, enabled=progress, unit=" mm")

    def on_step(step: int, loss: float) -> None:
        bar.update(1, loss)
        if (step + 1) % 100 == 0:
            log.write(json.dumps({"step": step + 1, "loss_mm": loss, "elapsed_s": time.time() - started}) + "\n")
            log.flush()

    def on_check(step: int, error: float) -> None:
        checks.append({"step": step, "error_mm": round(error, 3)})
        log.write(json.dumps({"step": step, "validation_error_mm": error, "elapsed_s": time.time() - started}) + "\n")
        log.flush()

    model = train_forecaster(windows, model_config, iterations=config.iterations, batch_size=config.batch_size, lr=config.lr,
                             seed=config.seed, mirror_perm=skeletons.get(config.skeleton).mirror_permutation(),
                             velocity_weight=config.velocity_weight, horizon_power=config.horizon_power, ema=config.ema,
                             time_reversed=config.time_reversed, on_step=on_step, validation=validation,
                             check_every=config.check_every, on_check=on_check)
    bar.close()
    log.close()
    model.config = model.config.model_copy(update={"training": {
        "data": f"{dataset_of(config.skeleton).title} train split, clean windows ({model_config.observed} + {config.future} frames, 25 fps, {config.skeleton}), stride "
                f"{config.stride}{' (each read at every start within it)' if config.all_starts else ''}, phases {config.phases}, mirrored",
        "iterations": config.iterations, "batch_size": config.batch_size, "seed": config.seed,
        "velocity_weight": config.velocity_weight, "horizon_power": config.horizon_power, "ema": config.ema,
        **({"time_reversed": True} if config.time_reversed else {}),
        **({"speeds": list(config.speeds)} if config.speeds != [1.0] else {}),
        **({"held_out": list(config.held_out)} if config.held_out else {}),
        **({"step_choice": {"how": f"mean per-joint error over the {VALIDATION_HORIZON} future frames of {len(validation)} windows of "
                                  f"{described} (stride {config.validation_stride}); the lowest kept",
                           "checks": checks, "chosen_step": min(checks, key=lambda c: c["error_mm"])["step"]}}
           if checks else {}),
        "wall_time_s": round(time.time() - started, 1), "machine": f"{platform.machine()}, {torch.get_num_threads()} threads, cpu",
    }})
    return model.save_pretrained(out / "final")
