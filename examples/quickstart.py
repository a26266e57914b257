"""Repair an occluded sequence and forecast from it, in a few lines.

    python examples/quickstart.py [--input walk.npz]
"""

import argparse

import numpy as np
import torch

import posefix
from posefix import LinearInterpolation, Pipeline, Repairer
from posefix.adapters import ZeroVelocity
from posefix.corrupt import corrupt
from posefix.demo import sample_path
from posefix.metrics import r_ade

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--input", default=str(sample_path()), help="a complete .npz sequence (default: the bundled sample)")
args = parser.parse_args()
torch.manual_seed(0)  # the Repairer draws samples: a fixed seed prints the same numbers on every run

sequence = posefix.load(args.input)
observed = sequence.positions[:50]
occluded = corrupt(observed, "random-joints-0.4", 0, sequence.skeleton)  # NaN marks missing joints

for name, pre in [("linear interpolation", LinearInterpolation()), ("Repairer", Repairer.from_pretrained("cmu25"))]:
    pipe = Pipeline(pre=pre, predictor=ZeroVelocity(sequence.skeleton))
    out = pipe(occluded.positions, horizon=25)
    error = r_ade(out.repaired, observed, ~occluded.mask)
    print(f"{name:>22}: r-ADE {error:5.1f} mm, forecast {out.forecast.shape}, "
          f"repair {1000 * out.timings['pre']:.0f} ms")
    if out.uncertainty is not None:
        print(f"{'':>22}  mean uncertainty of repaired joints {np.mean(out.uncertainty[~occluded.mask]):.1f} mm")
