"""Long sequences: time and peak memory of one repair against the sequence's length (and the memory beyond the
arrays the repair returns: the positions, the uncertainty and the samples).

Each length runs in a fresh process (peak memory is a process's high-water mark): the test-split
recordings at 25 fps, joined and repeated to the length, with 20% of joints missing at random.
Linear interpolation runs beside each Repairer, so the ratio is measured in the same run.

    python -m posefix.bench.long --method repairer --frames 100000   # one measurement, as JSON
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

from posefix.bench.records import Record

MISSING_FRACTION = 0.2


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports kilobytes


def measure(method: str, frames: int, model: str = "cmu25", data=None, threads: int = 2) -> dict:
    """Repair one sequence of ``frames`` frames in this process; seconds and peak memory above the start."""
    import torch

    from posefix.baselines import LinearInterpolation
    from posefix.io.dataset import find_data_root, load_split
    from posefix.models import Repairer

    torch.set_num_threads(threads)
    recordings = np.concatenate([seq.positions for _, seq in load_split(find_data_root(data), "test", fps=25.0, skeleton="cmu25")])
    sequence = np.resize(recordings, (frames,) + recordings.shape[1:]).astype(np.float32)
    mask = np.random.default_rng(0).random(sequence.shape[:2]) > MISSING_FRACTION
    values = np.where(mask[..., None], sequence, np.nan).astype(np.float32)
    stage = Repairer.from_pretrained(model) if method == "repairer" else LinearInterpolation()
    stage.repair(values[:100], seed=0)  # loaded and warmed up before the baseline is taken
    start_mb, start = _peak_mb(), time.perf_counter()
    result = stage.repair(values, seed=0)
    seconds = time.perf_counter() - start
    assert np.isfinite(result.positions).all()
    returned = sum(a.nbytes for a in (result.positions, result.uncertainty, result.samples) if a is not None)
    return {"method": method, "frames": frames, "seconds": seconds, "peak_mb_above_start": _peak_mb() - start_mb,
            "input_mb": values.nbytes / 2**20, "output_mb": returned / 2**20}


def run_long_bench(lengths, *, model: str = "cmu25", data=None, methods=("linear-interp", "repairer"),
                   on_progress=None) -> list[Record]:
    records = []
    for frames in lengths:
        for method in methods:
            command = [sys.executable, "-m", "posefix.bench.long", "--method", method, "--frames", str(frames),
                       "--model", model] + (["--data", str(data)] if data else [])
            result = subprocess.run(command, capture_output=True, text=True, check=True)
            found = json.loads(result.stdout.strip().splitlines()[-1])
            common = dict(corruption=f"{frames} frames", n_windows=1, seconds=found["seconds"], task="long")
            records += [
                Record(method, metric="seconds", value=found["seconds"], **common),
                Record(method, metric="ms per frame", value=1000 * found["seconds"] / frames, **common),
                Record(method, metric="peak MB above start", value=found["peak_mb_above_start"], **common),
                Record(method, metric="input MB", value=found["input_mb"], **common),
                Record(method, metric="output MB", value=found["output_mb"], **common),
                # What the repair needs beyond the arrays it returns: flat in the length when long input is segmented.
                # (0 where the output fitted under the high-water mark the process had already reached)
                Record(method, metric="working MB", value=max(found["peak_mb_above_start"] - found["output_mb"], 0.0),
                       **common),
            ]
            if on_progress:
                on_progress()
    return records


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", choices=["repairer", "linear-interp"], required=True)
    parser.add_argument("--frames", type=int, required=True)
    parser.add_argument("--model", default="cmu25")
    parser.add_argument("--data")
    args = parser.parse_args()
    print(json.dumps(measure(args.method, args.frames, args.model, args.data)))
