"""The live benchmark: per-frame latency of ``posefix.Stream`` at batch 1, and how far its causal repair of the
newest frame is from the truth and from the offline repair of the same frame (which sees later frames too)."""

from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np
import torch

from posefix.bench.protocols import WindowSet
from posefix.bench.records import Record
from posefix.bench.repair import corrupt_windows
from posefix.metrics import joint_errors
from posefix.stream import Stream

STREAM_PATTERNS = ("random-joints-0.2", "leg-arm", "missing-frames", "estimator")
# Windows a quick run plays (every frame of each, twice a pattern): minutes, whatever the protocol.
QUICK_WINDOWS = 40


@contextmanager
def network_clock(stage):
    """Seconds spent inside ``stage.network``'s forward passes while the context is open (a one-item list, updated
    as they run); stays at 0 for a stage without a network."""
    spent, started = [0.0], []
    network = getattr(stage, "network", None)
    if not isinstance(network, torch.nn.Module):
        yield spent
        return

    def start(module, inputs):
        started.append(time.perf_counter())

    def stop(module, inputs, output):
        spent[0] += time.perf_counter() - started.pop()

    hooks = [network.register_forward_pre_hook(start), network.register_forward_hook(stop)]
    try:
        yield spent
    finally:
        for hook in hooks:
            hook.remove()


def run_stream_bench(windows: WindowSet, repairer, *, patterns=STREAM_PATTERNS, every: int = 10, samples: int = 1,
                     threads: int = 2, seed: int = 0, compare: dict | None = None, reference=None,
                     on_progress=None) -> list[Record]:
    """Every ``every``-th window is played frame by frame (its first frames warm the stream up like any other), with
    the stream's settings (``RepairStage.for_stream``) and, beside them, with the stage as given (what they buy);
    each of ``compare`` ({label: stage}, e.g. the offline model of a stream model) is played with the stream's
    settings beside them. The offline repair set beside every row is ``reference``'s (default: ``repairer``'s).
    The newest frame's error is given over every frame and, apart, over the frames pushed once every stream played
    holds a full window (what a stream that has run a while returns; in windows as long as the longest stream's,
    only the last). The share of the time spent in the network's forward passes says how much of the latency a
    cheaper network could remove; the rest is the hand-made steps around it and the Python between them."""
    torch.set_num_threads(threads)
    clean = windows.windows[::every]
    records = []
    common = dict(task="stream", protocol=windows.protocol, n_windows=len(clean))
    name = f"stream ({samples} sample{'s' if samples > 1 else ''})"
    played = [(name, repairer, True), (f"{name}, offline settings", repairer, False)]
    played += [(f"{label}: {name}", stage, True) for label, stage in (compare or {}).items()]
    reference = repairer if reference is None else reference
    settled = max(Stream(stage, fps=windows.fps).window for _, stage, _ in played)
    for pattern in patterns:
        observed, mask = corrupt_windows(clean, pattern, windows.skeleton, seed)
        offline = reference.repair(observed, mask, fps=windows.fps, samples=samples, seed=seed).positions
        for method, stage, stream_settings in played:
            latencies, live_errors, offline_errors, apart, full_window = [], [], [], [], []
            with network_clock(stage) as in_network:
                for w in range(len(clean)):
                    stream = Stream(stage, fps=windows.fps, samples=samples, seed=seed, stream_settings=stream_settings)
                    for t in range(clean.shape[1]):
                        start = time.perf_counter()
                        frame = stream.push(observed[w, t])
                        latencies.append(time.perf_counter() - start)
                        missing = ~mask[w, t]
                        if missing.any() and t >= 1:
                            live_errors.append(joint_errors(frame.position, clean[w, t])[missing])
                            offline_errors.append(joint_errors(offline[w, t], clean[w, t])[missing])
                            apart.append(joint_errors(frame.position, offline[w, t])[missing])
                            if t + 1 >= settled:
                                full_window.append(live_errors[-1])
            ms = np.array(latencies) * 1000
            metrics = [("ms per frame (median)", np.median(ms)), ("ms per frame (95th percentile)", np.percentile(ms, 95)),
                       ("share of the time in the network (%)", 100 * in_network[0] / max(ms.sum() / 1000, 1e-12)),
                       ("newest-frame r-ADE (mm)", np.concatenate(live_errors).mean())]
            if full_window:  # windows shorter than the stream's never fill it
                metrics.append(("newest-frame r-ADE, full window held (mm)", np.concatenate(full_window).mean()))
            metrics += [("offline r-ADE, same frames (mm)", np.concatenate(offline_errors).mean()),
                        ("newest frame to offline repair (mm)", np.concatenate(apart).mean())]
            for metric, value in metrics:
                records.append(Record(method, pattern, metric, float(value), seconds=float(ms.sum() / 1000), **common))
        if on_progress:
            on_progress()
    return records
