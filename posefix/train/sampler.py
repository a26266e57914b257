"""Choose a Repairer's default sampler (DDIM steps x samples) on train-split windows, never on test.

Every candidate repairs the same seeded corruptions of the same windows; the one with the lowest mean
r-ADE over the patterns becomes the model's default, and the scores are recorded in its config.
Windows come from motion the Repairer has not fitted (the data set's validation split, or the train-split
files it held out of training) where there is some, else from the whole train split.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, PositiveInt

from posefix.bench.repair import corrupt_windows
from posefix.corrupt import check_patterns
from posefix.errors import PosefixInputError
from posefix.io.dataset import find_root, load_split, windows
from posefix.metrics import r_ade
from posefix.models.repairer import Repairer
from posefix.train.progress import TrainingProgress
from posefix.train.windows import validation_sequences


class ChooseSamplerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: str = Field(description="the Repairer (name or folder); it is copied, never edited in place")
    out: str = Field(description="folder for the Repairer with its chosen sampler")
    data: str | None = None
    windows: PositiveInt = Field(150, description="windows scored (50 frames apart, drawn with seed 0)")
    corruption_seed: int = 123
    patterns: list[str] = ["random-joints-0.1", "random-joints-0.4", "leg-arm", "structured-leg"]
    samplers: list[tuple[PositiveInt, PositiveInt]] = Field([(1, 1), (1, 5), (2, 5), (3, 5), (5, 5)],
                                                            description="(DDIM steps, samples) candidates; those the "
                                                            "model does not offer (Repairer.offered_steps) are skipped")
    threads: PositiveInt | None = None


def sampler_windows(model: Repairer, data: str | None, count: int) -> tuple[np.ndarray, str]:
    """(N, W, J, 3) clean windows and a sentence saying where they come from: validation motion
    (posefix.train.windows.validation_sequences) where there is some, else the train split."""
    found = validation_sequences(data, model.skeleton, model.config.fps, model.config.training.get("held_out", []))
    if found is None:
        root = find_root(data, model.skeleton, "train")
        found = [seq for _, seq in load_split(root, "train", fps=model.config.fps, skeleton=model.skeleton)], "the train split"
    sequences, where = found
    pool = windows(sequences, model.config.window, 50)
    pick = np.random.default_rng(0).choice(len(pool), min(count, len(pool)), replace=False)
    return pool[pick], f"{len(pick)} windows of {model.config.window} frames (stride 50, seed 0) from {where}"


def choose_sampler(config: ChooseSamplerConfig, *, progress: bool = True) -> Path:
    if config.threads:
        torch.set_num_threads(config.threads)
    check_patterns(config.patterns)
    model = Repairer.from_pretrained(config.model)
    clean, source = sampler_windows(model, config.data, config.windows)
    offered = model.offered_steps()
    candidates = [(steps, samples) for steps, samples in config.samplers if steps in offered]
    if not candidates:
        raise PosefixInputError(f"none of the samplers {config.samplers} is offered by {config.model} "
                                f"(it answers for steps {offered[:5]}...)")
    names = [f"{steps}x{samples}" for steps, samples in candidates]
    scores: dict[str, dict[str, float]] = {}
    bar = TrainingProgress(len(config.patterns) * len(names), enabled=progress, unit=" mm", quantity="r-ADE", label="choosing the sampler")
    for pattern in config.patterns:
        observed, mask = corrupt_windows(clean, pattern, model.skeleton, seed=config.corruption_seed)
        scores[pattern] = {}
        for name, (steps, samples) in zip(names, candidates):
            repaired = model.repair(observed, mask, steps=steps, samples=samples, seed=0).positions
            scores[pattern][name] = round(r_ade(repaired, clean, ~mask), 2)
            bar.update(1, scores[pattern][name])
    bar.close()
    mean = {name: float(np.mean([scores[p][name] for p in config.patterns])) for name in names}
    steps, samples = candidates[names.index(min(mean, key=mean.get))]
    choice = {"how": f"r-ADE (mm) on {source}, corruption seed {config.corruption_seed}, mean of the samples; "
                     "lowest mean over the patterns chosen",
              **scores, "chosen": f"{steps} steps x {samples} samples",
              "not offered": [f"{a}x{b}" for a, b in config.samplers if (a, b) not in candidates]}
    model.config = model.config.model_copy(update={"default_steps": steps, "default_samples": samples,
                                                   "training": dict(model.config.training, sampler_choice=choice)})
    return model.save_pretrained(Path(config.out))
