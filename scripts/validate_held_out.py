"""Compare Repairers on train-split files held out of their training, without reading the test split.

    python scripts/validate_held_out.py runs/repairer-a/final runs/repairer-b/final [--file NAME ...]

Windows of 50 observed + 25 future frames (stride 10) from the held-out files are corrupted with
``--pattern`` (default leg-arm) under ``--seeds`` seeds; each Repairer repairs the observed part with
its default sampler, and the shipped MLP forecaster (cmu25-mlp) forecasts from the repair. Printed per
Repairer, as means over the seeds: the MLP's MPJPE at 80 and 160 ms (and how far above its forecast
from the clean observation), its 80 ms MPJPE when the last two frames are put back exactly (how much of
the excess the rest of the window causes), the last-frame error of the missing joints and the r-ADE
over the window. ``--cases`` adds, per Repairer, the missing joints of the last frame split by how many
frames they had been hidden for at the end and whether a skeleton neighbour (parent or child) is seen in
the last frame: their last-frame error, the error of the MLP forecasting the same frame from the clean
frames before the joint was hidden (what a clean-input forecaster knows there; for runs of 3 frames or
more, from 3 frames before: a lower bar than the longer runs set), and the MLP's 80 ms excess at the joint.

The files default to the first Repairer's ``training.held_out``. A Repairer that trained on any of
them is marked: its scores there measure fitting, not generalisation.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from posefix import skeletons
from posefix.baselines import interpolation_span
from posefix.bench.repair import corrupt_windows
from posefix.io.dataset import find_data_root, load_split, windows
from posefix.metrics import joint_errors, mpjpe_at, r_ade
from posefix.models.forecaster import MLPForecaster
from posefix.models.repairer import Repairer

OBSERVED, FUTURE, STRIDE = 50, 25, 10


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("models", nargs="+", help="Repairer names or folders")
    parser.add_argument("--file", action="append", default=None, help="held-out train file (repeat); default: the "
                        "first model's training.held_out")
    parser.add_argument("--pattern", default="leg-arm", help="corruption of the observed frames")
    parser.add_argument("--seeds", type=int, default=3, help="corruption seeds to average over")
    parser.add_argument("--data", default=None, help="CMU-Mocap folder (default ../shared/data/cmu_mocap)")
    parser.add_argument("--cases", action="store_true", help="split the last-frame error and the 80 ms excess of the "
                        "missing joints by case")
    args = parser.parse_args()
    torch.set_num_threads(2)

    repairers = {name: Repairer.from_pretrained(name) for name in args.models}
    files = args.file or repairers[args.models[0]].config.training.get("held_out", [])
    if not files:
        parser.error(f"{args.models[0]} held no file out of training; name the files with --file")
    found = {name: seq for name, seq in load_split(find_data_root(args.data), "train", fps=25.0, skeleton="cmu25")
             if name in files}
    if len(found) != len(set(files)):
        parser.error(f"{sorted(set(files) - set(found))} not in the train split")
    short = sorted(name for name, seq in found.items() if seq.num_frames < OBSERVED + FUTURE)
    if len(short) == len(found):
        parser.error(f"every file is shorter than a window of {OBSERVED + FUTURE} frames; name longer ones")
    if short:
        print(f"skipped, shorter than {OBSERVED + FUTURE} frames: {', '.join(short)}")
    used = [name for name in found if name not in short]
    clean = windows([found[name] for name in used], OBSERVED + FUTURE, STRIDE)
    past, future = clean[:, :OBSERVED], clean[:, OBSERVED:]
    forecaster = MLPForecaster.from_pretrained("cmu25")

    def forecast(observed: np.ndarray, frames: int = FUTURE) -> np.ndarray:
        return forecaster.predict(torch.from_numpy(np.ascontiguousarray(observed, dtype=np.float32)), frames).numpy()

    def horizon_errors(prediction: np.ndarray) -> dict[int, float]:
        return mpjpe_at(prediction, future, horizons_ms=(80, 160))

    clean_prediction = forecast(past)
    baseline = horizon_errors(clean_prediction)
    print(f"{len(used)} files, {len(clean)} windows, {args.pattern} x {args.seeds} seeds; "
          f"MLP from the clean observation: 80 ms {baseline[80]:.3f}, 160 ms {baseline[160]:.3f} mm")
    corrupted = [corrupt_windows(past, args.pattern, "cmu25", seed=seed) for seed in range(args.seeds)]
    clean_80 = joint_errors(clean_prediction[:, 1], future[:, 1])
    # The clean-input forecaster's error for the last observed frame, k frames ahead of the frames it is given.
    ahead = {k: joint_errors(forecast(np.concatenate([np.repeat(past[:, :1], k, axis=1), past[:, :-k]], axis=1), k)[:, -1],
                             past[:, -1]) for k in range(1, MAX_HIDDEN + 1)} if args.cases else {}
    for name, repairer in repairers.items():
        scores, cases = [], []
        for observed, mask in corrupted:
            repaired = repairer.repair(observed, mask, seed=0).positions
            prediction = forecast(repaired)
            errors = horizon_errors(prediction)
            last_frame = joint_errors(repaired[:, -1], past[:, -1])
            if args.cases:
                cases.append(last_frame_cases(mask, last_frame, ahead, joint_errors(prediction[:, 1], future[:, 1]) - clean_80))
            # The same forecast with the last two frames exact: what the rest of the window costs.
            ends_exact = np.concatenate([repaired[:, :-2], past[:, -2:]], axis=1)
            scores.append((errors[80], errors[160], last_frame[~mask[:, -1]].mean(), r_ade(repaired, past, ~mask),
                           horizon_errors(forecast(ends_exact))[80]))
        at80, at160, last, window, ends_exact = np.mean(scores, axis=0)
        seen = sorted(set(used) - set(repairer.config.training.get("held_out", [])))
        mark = f"  (trained on {len(seen)} of these files)" if seen else ""
        print(f"{name}: MLP 80 ms {at80:.3f} (+{100 * (at80 / baseline[80] - 1):.2f}%), 160 ms {at160:.3f} "
              f"(+{100 * (at160 / baseline[160] - 1):.2f}%), 80 ms with the last two frames exact {ends_exact:.3f}; "
              f"last frame {last:.2f}, r-ADE {window:.2f} mm{mark}")
        if args.cases:
            print_cases(np.concatenate(cases))


MAX_HIDDEN = 3  # runs hidden this long or longer at the window's end form one case


def last_frame_cases(mask: np.ndarray, error: np.ndarray, ahead: dict[int, np.ndarray], excess: np.ndarray) -> np.ndarray:
    """One row per joint missing in the last frame: frames hidden at the end (capped at MAX_HIDDEN), whether a
    skeleton neighbour is seen in the last frame (0/1), its last-frame error, the clean-input forecaster's error
    for that frame from the frames before the joint was hidden, and the forecast's 80 ms excess at the joint."""
    bones = skeletons.get("cmu25").bones()
    neighbour_seen = np.zeros((len(mask), mask.shape[2]), dtype=bool)
    for a, b in bones:
        neighbour_seen[:, a] |= mask[:, -1, b]
        neighbour_seen[:, b] |= mask[:, -1, a]
    hidden = interpolation_span(mask)[:, -1] // 2  # (N, J) frames hidden at the end (an edge gap spans twice that)
    rows = []
    for w, j in zip(*np.nonzero(~mask[:, -1])):
        k = min(hidden[w, j], MAX_HIDDEN)
        rows.append((k, neighbour_seen[w, j], error[w, j], ahead[k][w, j], excess[w, j]))
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def print_cases(rows: np.ndarray) -> None:
    if not len(rows):
        print("  no joint is missing in the last frame of any window")
        return
    print("  hidden at the end | neighbour seen | share | last frame | clean-input MLP to that frame | 80 ms excess (mm)")
    for k in range(1, MAX_HIDDEN + 1):
        for seen in (False, True):
            pick = rows[(rows[:, 0] == k) & (rows[:, 1] == seen)]
            if len(pick):
                label = f"{k}+ frames" if k == MAX_HIDDEN else f"{k} frame{'s' * (k > 1)}"
                print(f"  {label} | {'yes' if seen else 'no'} | {100 * len(pick) / len(rows):.1f}% | {pick[:, 2].mean():.2f} | "
                      f"{pick[:, 3].mean():.2f} | {pick[:, 4].mean():.2f}")


if __name__ == "__main__":
    main()
