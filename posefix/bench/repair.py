"""The repair benchmark: every corruption, every available method, r-ADE and denoising error."""

from __future__ import annotations

import time

import numpy as np
from scipy.stats import spearmanr

from posefix.bench.protocols import WindowSet
from posefix.bench.records import Record
from posefix.corrupt import NOISY_PATTERNS, PATTERNS, corrupt
from posefix.metrics import acceleration_error, joint_errors
from posefix.outliers import find_outliers
from posefix.pipeline import Pipeline
from posefix.stages import RepairStage


def corrupt_windows(clean: np.ndarray, pattern: str, skeleton: str, seed: int = 0, *, jumps: bool = False):
    """The same seeded corruption for every run: window i uses Generator([seed, i]). ``jumps``: also the (N, T, J)
    outlier jumps the pattern made (all False for a pattern that makes none)."""
    corrupted = [corrupt(w, pattern, np.random.default_rng([seed, i]), skeleton) for i, w in enumerate(clean)]
    positions, mask = np.stack([c.positions for c in corrupted]), np.stack([c.mask for c in corrupted])
    if not jumps:
        return positions, mask
    made = np.stack([c.jumps if c.jumps is not None else np.zeros_like(c.mask) for c in corrupted])
    return positions, mask, made


def _mean_error(pred, target, where) -> float:
    errors = joint_errors(pred, target)
    return float(errors[where].mean()) if where.any() else float("nan")


def _oracle(samples: np.ndarray, target: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Per window, the sample closest to the ground truth over ``where`` (not usable at run time)."""
    errors = np.linalg.norm(samples - target[None], axis=-1)  # (S, B, T, J)
    per_window = (errors * where[None]).sum(axis=(2, 3)) / np.maximum(where.sum(axis=(1, 2)), 1)[None]
    best = per_window.argmin(axis=0)
    return samples[best, np.arange(samples.shape[1])]


def run_repair_bench(
    windows: WindowSet,
    methods: dict[str, RepairStage],
    *,
    patterns=PATTERNS,
    seed: int = 0,
    samples: int = 5,
    steps: int | None = None,
    on_progress=None,
    suffix: str = "",
    denoise_only=(),
) -> list[Record]:
    """Records of r-ADE (missing joints; over all frames and in the last frame only), for noisy patterns the error
    on observed joints before/after, and for stages that report an uncertainty the fraction of missing joints whose
    error is within it and the rank correlation of the two. ``suffix`` is appended to every method's name (a rate, say).
    Methods named in ``denoise_only`` (smoothers, interpolation otherwise) run on the noisy patterns with denoise only."""
    clean = windows.windows
    records: list[Record] = []
    common = dict(n_windows=len(clean), task="repair", protocol=windows.protocol)
    for pattern in patterns:
        observed, mask, jumps = corrupt_windows(clean, pattern, windows.skeleton, seed, jumps=True)
        missing = ~mask
        # The last frame has no later observation to go by, and it is the frame a forecaster reads most.
        last_missing = np.zeros_like(missing)
        last_missing[:, -1] = missing[:, -1]
        noisy = pattern in NOISY_PATTERNS
        if noisy:
            records.append(Record(f"input (no repair){suffix}", pattern, "observed error", _mean_error(np.nan_to_num(observed), clean, mask), seconds=0.0, **common))
            records.append(Record(f"input (no repair){suffix}", pattern, "MPJPE", _mean_error(np.nan_to_num(observed), clean, mask),
                                  seconds=0.0, **common))
            records.append(Record(f"input (no repair){suffix}", pattern, "acceleration error",
                                  acceleration_error(np.nan_to_num(observed), clean, mask), seconds=0.0, **common))
            flagged = find_outliers(observed, mask).mask
            if jumps.any():
                found = (flagged & jumps).sum()
                records.append(Record(f"outlier flags{suffix}", pattern, "precision", found / max(flagged.sum(), 1),
                                      seconds=0.0, **common))
                records.append(Record(f"outlier flags{suffix}", pattern, "recall", found / jumps.sum(),
                                      seconds=0.0, **common))
        for name, method in methods.items():
            pipeline = Pipeline(pre=method)  # the code users run: the numbers are the Pipeline's
            runs = [] if name in denoise_only else [(f"{name}{suffix}", False, False)]
            if noisy and method.denoises:
                runs.append((f"{name} (denoise){suffix}", True, False))
                # What flagging the jumps (posefix.outliers) and repairing them as missing buys.
                runs.append((f"{name} (denoise, outliers dropped){suffix}", True, True))
            for label, denoise, drop in runs:
                options = {key: value for key, value in (("samples", samples), ("steps", steps), ("denoise", denoise))
                           if key in method.options}
                start = time.perf_counter()
                used = mask & ~flagged if drop else mask
                result = pipeline(observed, used, fps=windows.fps, seed=seed, repair_options=options)
                seconds = time.perf_counter() - start
                records.append(Record(label, pattern, "r-ADE", _mean_error(result.repaired, clean, missing), seconds=seconds, **common))
                records.append(Record(label, pattern, "r-ADE last frame", _mean_error(result.repaired, clean, last_missing),
                                      seconds=seconds, **common))
                if noisy:
                    records.append(Record(label, pattern, "observed error", _mean_error(result.repaired, clean, mask), seconds=seconds, **common))
                    records.append(Record(label, pattern, "MPJPE", _mean_error(result.repaired, clean, np.ones_like(mask)),
                                          seconds=seconds, **common))
                    records.append(Record(label, pattern, "acceleration error", acceleration_error(result.repaired, clean),
                                          seconds=seconds, **common))
                if method.reports_uncertainty and result.uncertainty is not None and not denoise and missing.any():
                    errors = joint_errors(result.repaired, clean)[missing]
                    radius = result.uncertainty[missing]
                    records.append(Record(label, pattern, "within uncertainty", float((errors <= radius).mean()),
                                          seconds=seconds, **common))
                    records.append(Record(label, pattern, "uncertainty rank correlation",
                                          float(spearmanr(radius, errors)[0]), seconds=seconds, **common))
                drawn = result.repaired_samples
                if drawn is not None and len(drawn) > 1:
                    best = _oracle(drawn, clean, missing)
                    records.append(Record(f"{label} oracle best-of-{len(drawn)}", pattern, "r-ADE",
                                          _mean_error(best, clean, missing), seconds=seconds, kind=f"oracle best-of-{len(drawn)}", **common))
            if on_progress:
                on_progress()
    return records
