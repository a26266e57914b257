"""Choose a Repairer's default sampler on train-split windows and record the choice in its config.

    python scripts/choose_sampler.py pretrained/cmu25-repairer

Scores DDIM steps x samples by r-ADE (mean of the samples, rigid lengths kept) on 150 train-split
windows of 50 frames (stride 50, drawn with seed 0; corruption seed 123), picks the sampler with the
lowest mean r-ADE over the patterns, and writes the scores, the choice and the new defaults into
``config.json`` (``training.sampler_choice``, ``default_steps``, ``default_samples``). Test files are
never read, so the choice does not tune on the benchmark.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from posefix.bench.repair import corrupt_windows
from posefix.io.dataset import find_data_root, load_split, windows
from posefix.metrics import r_ade
from posefix.models.repairer import Repairer

PATTERNS = ("random-joints-0.1", "random-joints-0.4", "leg-arm", "structured-leg")
SAMPLERS = ((1, 1), (1, 5), (2, 5), (3, 5), (5, 5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--data", default=None, help="CMU-Mocap folder (default ../shared/data/cmu_mocap)")
    args = parser.parse_args()
    torch.set_num_threads(2)

    model = Repairer.from_pretrained(args.folder)
    sequences = [seq for _, seq in load_split(find_data_root(args.data), "train", fps=model.config.fps, skeleton="cmu25")]
    pool = windows(sequences, model.config.window, 50)
    clean = pool[np.random.default_rng(0).choice(len(pool), 150, replace=False)]
    scores: dict[str, dict[str, float]] = {}
    for pattern in PATTERNS:
        observed, mask = corrupt_windows(clean, pattern, "cmu25", seed=123)
        scores[pattern] = {}
        for steps, samples in SAMPLERS:
            repaired = model.repair(observed, mask, steps=steps, samples=samples, seed=0).positions
            scores[pattern][f"{steps}x{samples}"] = round(r_ade(repaired, clean, ~mask), 2)
        print(pattern, scores[pattern], flush=True)
    mean = {key: float(np.mean([scores[p][key] for p in PATTERNS])) for key in scores[PATTERNS[0]]}
    steps, samples = map(int, min(mean, key=mean.get).split("x"))

    path = args.folder / "config.json"
    config = json.loads(path.read_text())
    config["default_steps"], config["default_samples"] = steps, samples
    config.setdefault("training", {})["sampler_choice"] = {
        "how": "r-ADE (mm) on 150 train-split windows (50 frames, stride 50, seed 0), corruption seed 123, "
               "mean of the samples, rigid lengths kept; lowest mean over the patterns chosen",
        **scores, "chosen": f"{steps} steps x {samples} samples",
    }
    path.write_text(json.dumps(config, indent=1) + "\n")
    print(f"chose {steps} steps x {samples} samples; wrote {path}")


if __name__ == "__main__":
    main()
