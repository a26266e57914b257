"""The forecasting benchmark: predictors on clean and corrupted observations, with each repair stage,
with and without a Refiner after them, and TCD reading corrupted observations itself.

Rows for a corruption follow the paper's tables: the predictor on the raw
observation (``raw (missing = 0) + P``; TCD reads the mask itself), after a
repair stage (``repairer + P``, Pre+), and after the Repairer with the
Refiner behind the predictor (``repairer + P + refiner``, Pre+Post).
Stochastic rows are the mean of their samples; oracle best-of-N rows are
labelled and kept apart.
"""

from __future__ import annotations

import time

import numpy as np

from posefix.bench.protocols import WindowSet, protocol_mpjpe
from posefix.bench.published import published_rows
from posefix.bench.records import Record
from posefix.bench.repair import corrupt_windows
from posefix.corrupt import PATTERNS
from posefix.pipeline import Pipeline
from posefix.stages import Predictor, RepairStage, predictor_key

REFINED_WITH = "repairer"  # the repair stage the Pre+Post rows use


def _oracle(samples: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Per window, the sample with the lowest mean error over the horizon (needs the ground truth)."""
    errors = np.linalg.norm(samples - target[None], axis=-1).mean(axis=(2, 3))  # (S, B)
    return samples[errors.argmin(axis=0), np.arange(samples.shape[1])]


class _Scorer:
    def __init__(self, windows: WindowSet):
        self.windows, self.records = windows, []
        self.common = dict(n_windows=len(windows.past), task="forecast", protocol=windows.protocol)

    def add(self, condition: str, label: str, forecast: np.ndarray, stages: dict[str, float], samples=None) -> None:
        w = self.windows
        for ms, value in protocol_mpjpe(w, forecast).items():
            self.records.append(Record(label, condition, f"{ms} ms", value, seconds=sum(stages.values()), **self.common))
        if samples is not None and len(samples) > 1:
            kind = f"oracle best-of-{len(samples)}"
            for ms, value in protocol_mpjpe(w, _oracle(samples, w.target)).items():
                self.records.append(Record(f"{label} {kind}", condition, f"{ms} ms", value, seconds=sum(stages.values()),
                                           kind=kind, **self.common))
        for stage, seconds in stages.items():
            self.records.append(Record(label, condition, f"{stage} ms/window", 1000 * seconds / len(w.past), seconds=seconds,
                                       kind="timing", **self.common))


def _timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def run_forecast_bench(
    windows: WindowSet,
    predictors: dict[str, Predictor],
    repairs: dict[str, RepairStage],
    *,
    refiner=None,
    tcd=None,
    patterns=PATTERNS,
    seed: int = 0,
    ablate: bool = False,
    on_progress=None,
) -> list[Record]:
    """MPJPE at the eight horizons for clean input and each corruption (see the module docstring).

    With ``ablate`` the clean rows also score the Refiner without each of its fitted steps (``... without tcd-gate``)
    and each predictor without each of its own (``mlp without mirror-average``).
    """
    scorer = _Scorer(windows)
    horizon = windows.future

    def predict_all(condition: str, prefix: str, observed: np.ndarray, repair_seconds: float, refine: bool,
                    ablate: bool = False) -> None:
        # The code users run: a Pipeline of the predictor (and the Refiner) on the repaired observation.
        post = refiner if refine else None
        for name, predictor in predictors.items():
            out = Pipeline(predictor=predictor, post=post)(observed, horizon=horizon, fps=windows.fps, seed=seed)
            stages = {"pre": repair_seconds, "predictor": out.timings["predictor"]} if prefix else {"predictor": out.timings["predictor"]}
            scorer.add(condition, f"{prefix}{name}", out.forecast, stages)
            # What a predictor's own steps around its network buy (the MLP's mirror average).
            for step in predictor.active_steps() if ablate and hasattr(predictor, "active_steps") else []:
                plain = Pipeline(predictor=predictor.without(step))(observed, horizon=horizon, fps=windows.fps, seed=seed)
                scorer.add(condition, f"{prefix}{name} without {step}", plain.forecast, stages)
            if post is not None:
                scorer.add(condition, f"{prefix}{name} + refiner", out.refined, {**stages, "post": out.timings["post"]},
                           out.refined_samples)
            # What each fitted step buys (the horizon blend, the TCD gate): the same Refiner without it.
            fitted = post.active_steps() if ablate and post is not None and hasattr(post, "active_steps") else []
            for step in fitted:
                plain = post.without(step).refine(observed, out.forecast, fps=windows.fps, seed=seed,
                                                  predictor=predictor_key(predictor))
                scorer.add(condition, f"{prefix}{name} + refiner without {step}", plain.positions,
                           {**stages, "post": out.timings["post"]}, plain.samples)

    def run_tcd(condition: str, label: str, observed: np.ndarray, mask, repair_seconds: float) -> None:
        out, seconds = _timed(tcd.forecast, observed, mask, horizon=horizon, seed=seed)
        stages = {"pre": repair_seconds, "predictor": seconds} if repair_seconds else {"predictor": seconds}
        scorer.add(condition, label, out.positions, stages, out.samples)

    predict_all("clean", "", windows.past, 0.0, refine=True, ablate=ablate)
    if windows.groups is not None:
        for label, kind, values in published_rows(windows.protocol, dict.fromkeys(windows.groups)):
            scorer.records += [Record(label, "clean", f"{ms} ms", value, seconds=0.0, kind=kind, **scorer.common)
                               for ms, value in values.items()]
    if tcd is not None:
        run_tcd("clean", "tcd", windows.past, None, 0.0)
    if on_progress:
        on_progress()
    for pattern in patterns:
        observed, mask = corrupt_windows(windows.past, pattern, windows.skeleton, seed)
        if tcd is not None:
            run_tcd(pattern, "tcd (reads the corrupted input)", observed, mask, 0.0)
        for repair_name, repair in repairs.items():
            result = Pipeline(pre=repair)(observed, mask, fps=windows.fps, seed=seed)
            seconds = result.timings["pre"]
            predict_all(pattern, f"{repair_name} + ", result.repaired, seconds, refine=repair_name == REFINED_WITH)
            if tcd is not None and repair_name == REFINED_WITH:
                run_tcd(pattern, f"{repair_name} + tcd", result.repaired, None, seconds)
        if on_progress:
            on_progress()
    return scorer.records
