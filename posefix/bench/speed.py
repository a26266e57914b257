"""Repair speed and accuracy per sampler setting: ms per window at batch 1, windows per second at
batch 64, and r-ADE on every window at random-joints-0.4 (steps versus error versus time).

The paper's network (``reference``) is timed in the same run, so the ratio is measured, not remembered.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from posefix.bench.records import Record
from posefix.bench.repair import corrupt_windows
from posefix.diffusion import reference_config
from posefix.metrics import r_ade
from posefix.models.repairer import Repairer

DEFAULT_SETTINGS = ((1, 1), (1, 5), (2, 1), (2, 5), (5, 1), (5, 5), (10, 5), (50, 1))  # (steps, samples); 50 steps = DDPM


def _time(fn, repeats: int, warm_up: bool = True) -> float:
    if warm_up:
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def run_speed_bench(repairer: Repairer, clean: np.ndarray, *, settings=DEFAULT_SETTINGS, repeats: int = 5,
                    with_reference: bool = True, threads: int = 2) -> list[Record]:
    """Times on corrupted (random-joints-0.4) windows of ``clean`` (T = window), errors on all of them."""
    torch.set_num_threads(threads)
    all_observed, all_mask = corrupt_windows(clean, "random-joints-0.4", repairer.skeleton)
    observed, mask = all_observed[:64], all_mask[:64]
    records = []
    common = dict(corruption="random-joints-0.4", task="speed", n_windows=1)
    offered = repairer.offered_steps()  # a sampler the model does not answer for is not timed either
    timed = [(steps, samples) for steps, samples in settings if steps in offered]
    at_batch_one = []  # (samples, seconds, label) of each setting
    for steps, samples in timed:
        label = f"{'ddpm' if steps == repairer.config.diffusion_steps else 'ddim'} {steps} steps x {samples} samples"
        # Batch 1 is timed first: right after a repair of every window (large arrays) it reads several times slower.
        one = _time(lambda: repairer.repair(observed[0], mask[0], steps=steps, samples=samples, seed=0), repeats)
        records.append(Record(label, metric="ms/window @ batch 1", value=one * 1000, seconds=one, **common))
        at_batch_one.append((samples, one, label))
        start = time.perf_counter()
        repaired = repairer.repair(all_observed, all_mask, steps=steps, samples=samples, seed=0).positions
        records.append(Record(label, metric="r-ADE (mm)", value=r_ade(repaired, clean, ~all_mask),
                              seconds=time.perf_counter() - start, **{**common, "n_windows": len(clean)}))
        many = _time(lambda: repairer.repair(observed, mask, steps=steps, samples=samples, seed=0), max(1, repeats // 2))
        records.append(Record(label, metric="windows/s @ batch 64", value=len(observed) / many, seconds=many,
                              **{**common, "n_windows": len(observed)}))
    if with_reference:
        # The paper's network through the same repair at its own sampler (DDPM over all its steps), once for every
        # sample count timed above: its repair is the mean of five samples, as the default here.
        reference = Repairer(repairer.config.model_copy(update={"network": reference_config(repairer.config.window, clean.shape[2]),
                                                            "trained_from_step": 0}))
        steps = reference.config.diffusion_steps
        for i, samples in enumerate(sorted({samples for _, samples in timed})):
            # One warm-up serves every sample count: a reference repair takes seconds (five samples, half a minute).
            ref = _time(lambda: reference.repair(observed[0], mask[0], steps=steps, samples=samples, seed=0), 1,
                        warm_up=i == 0)
            records.append(Record(f"reference (paper network, ddpm {steps} x {samples})", metric="ms/window @ batch 1",
                                  value=ref * 1000, seconds=ref, **common))
            records += [Record(label, metric=SPEEDUP, value=ref / seconds, seconds=0.0, **common)
                        for drawn, seconds, label in at_batch_one if drawn == samples]
    return records


SPEEDUP = "x faster than the paper network, same samples"


def run_forecast_speed_bench(windows: np.ndarray, *, tcd=None, refiner=None, predictors=None, repairer=None,
                             repeats: int = 5, threads: int = 2) -> list[Record]:
    """ms per forecast at batch 1 (one 50 + 25-frame window, defaults of each model), every stage alone."""
    torch.set_num_threads(threads)
    past = windows[0, :50]
    records = []
    common = dict(corruption="clean", task="speed", n_windows=1, metric="ms/forecast @ batch 1")

    def add(label: str, fn) -> None:
        seconds = _time(fn, repeats)
        records.append(Record(label, value=seconds * 1000, seconds=seconds, **common))

    if repairer is not None:
        observed, mask = corrupt_windows(windows[:1, :50], "leg-arm", repairer.skeleton)
        add("repairer (leg-arm, 50 frames)", lambda: repairer.repair(observed[0], mask[0], seed=0))
    for name, predictor in (predictors or {}).items():
        add(name, lambda p=predictor: p.predict(torch.from_numpy(past[None]), 25))
    if tcd is not None:
        add(f"tcd ({tcd.config.default_samples} samples)", lambda: tcd.forecast(past, horizon=25, seed=0))
    if refiner is not None:
        held = np.repeat(past[-1:], 25, axis=0)
        add(f"refiner ({refiner.config.default_samples} samples, strength {refiner.config.default_strength})",
            lambda: refiner.refine(past, held))  # unseeded: a TCD gate cannot reuse its forecast of the same observation
    return records
