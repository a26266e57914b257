"""The recipe task ``choose-gap-steps``: keep each Repairer step for gaps longer than its window only where it pays.

Those steps (``posefix.bench.gaps.GAP_STEPS``) cannot act on windows the size of the network's, so they are chosen
on validation motion cut into 12 s pieces with one long gap each, the gaps of `posefix bench --task gaps`: a step
is dropped when the Repairer without it has no higher mean r-ADE over the gap patterns.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, PositiveInt

from posefix.bench.gaps import GAP_KINDS, GAP_STEPS, cut_pieces, run_gap_bench
from posefix.errors import PosefixInputError
from posefix.models.repairer import Repairer
from posefix.train.progress import TrainingProgress
from posefix.train.windows import validation_sequences


class ChooseGapStepsConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: str = Field(description="the Repairer (name or folder); it is copied, never edited in place")
    out: str = Field(description="folder for the Repairer with the steps kept")
    data: str | None = None
    held_out: list[str] | None = Field(None, description="train files to choose on where the data set has no "
                                       "validation split (default: the Repairer's own held_out)")
    gaps: list[PositiveInt] = Field([30, 60, 100, 150], description="gap lengths (frames at the model's rate)")
    pieces: PositiveInt = Field(40, description="12 s pieces of validation motion, evenly spread")
    samples: PositiveInt = 5
    seed: int = 0
    threads: int | None = None


def choose_gap_steps(config: ChooseGapStepsConfig, progress: bool = True) -> Path:
    """Score the Repairer with and without each long-gap step on validation gaps; save it without those that do not pay."""
    if config.threads:
        torch.set_num_threads(config.threads)
    start = time.time()
    source = Repairer.from_pretrained(config.model)
    held_out = config.held_out if config.held_out is not None else source.config.training.get("held_out", [])
    found = validation_sequences(config.data, source.skeleton, source.config.fps, held_out)
    if found is None:
        raise PosefixInputError(f"{source.skeleton} has no validation split and {config.model} held no train file out; "
                                "name the files to choose on with held_out")
    sequences, described = found
    pieces = cut_pieces(sequences, source.config.fps, config.pieces, f"validation recording ({described})")
    steps = [step for step in GAP_STEPS if step in source.active_steps()]
    variants = {"repairer": source, **{f"without {step}": source.without(step) for step in steps}}
    bar = TrainingProgress(len(variants) * len(GAP_KINDS) * len(config.gaps), enabled=progress, unit=" mm",
                           quantity="r-ADE", label="repairing long gaps")
    records = run_gap_bench(pieces, variants, skeleton=source.skeleton, gaps=config.gaps, fps=source.config.fps,
                            seed=config.seed, samples=config.samples, on_progress=lambda r: bar.update(1, r.value))
    bar.close()
    r_ade = {name: {r.corruption: round(r.value, 2) for r in records if r.method == name} for name in variants}
    mean = {name: float(np.mean(list(scores.values()))) for name, scores in r_ade.items()}
    dropped = [step for step in steps if mean[f"without {step}"] <= mean["repairer"]]
    record = {"on": f"{len(pieces)} pieces of 12 s from {described}, one gap each (posefix.bench.gaps), seed {config.seed}",
              "r_ade_mm": r_ade, "mean_r_ade_mm": {k: round(v, 2) for k, v in mean.items()}, "dropped": dropped,
              "wall_time_s": round(time.time() - start, 1), "repairer": str(config.model)}
    if progress:
        print(f"gap steps on {described}: mean r-ADE {mean['repairer']:.2f} mm; "
              + ", ".join(f"without {s} {mean[f'without {s}']:.2f}" for s in steps)
              + f"; dropped: {', '.join(dropped) or 'none'}")
    model = source.with_config(inference=[step for step in source.config.inference if step not in dropped],
                               training=dict(source.config.training, gap_steps=record))
    return model.save_pretrained(Path(config.out))
