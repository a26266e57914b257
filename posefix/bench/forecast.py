"""The forecasting benchmark: predictors on clean and corrupted observations, with each repair stage."""

from __future__ import annotations

import time

import numpy as np
import torch

from posefix.bench.protocols import WindowSet
from posefix.bench.records import Record
from posefix.bench.repair import corrupt_windows
from posefix.corrupt import PATTERNS
from posefix.metrics import HORIZON_MS, mpjpe_at
from posefix.stages import Predictor, RepairStage


def _forecast(predictor: Predictor, past: np.ndarray, horizon: int) -> np.ndarray:
    context = torch.from_numpy(np.ascontiguousarray(past[:, -predictor.observed_frames:], dtype=np.float32))
    return predictor.predict(context, horizon).detach().cpu().numpy()


def run_forecast_bench(
    windows: WindowSet,
    predictors: dict[str, Predictor],
    repairs: dict[str, RepairStage],
    *,
    patterns=PATTERNS,
    seed: int = 0,
    on_progress=None,
) -> list[Record]:
    """MPJPE at the eight horizons for: clean input, and each corruption repaired by each repair stage."""
    past, target = windows.past, windows.target
    records: list[Record] = []
    common = dict(n_windows=len(past), task="forecast", protocol=windows.protocol)

    def score(condition: str, label: str, observed: np.ndarray, repair_seconds: float) -> None:
        for name, predictor in predictors.items():
            start = time.perf_counter()
            forecast = _forecast(predictor, observed, windows.future)
            seconds = repair_seconds + time.perf_counter() - start
            for ms, value in mpjpe_at(forecast, target, windows.fps, HORIZON_MS).items():
                records.append(Record(f"{label}{name}", condition, f"{ms} ms", value, seconds=seconds, **common))

    score("clean", "", past, 0.0)
    if on_progress:
        on_progress()
    for pattern in patterns:
        observed, mask = corrupt_windows(past, pattern, windows.skeleton, seed)
        for repair_name, repair in repairs.items():
            start = time.perf_counter()
            repaired = repair.repair(observed, mask).positions
            score(pattern, f"{repair_name} + ", repaired, time.perf_counter() - start)
        if on_progress:
            on_progress()
    return records
