"""Repair a live stream frame by frame, from the past only, as a robot's perception loop would.

    python examples/live.py [--input walk.npz] [--model cmu25]

Plays the sequence one frame at a time through the skeleton's stream Repairer (`posefix.Stream.from_pretrained`)
and, beside it, the offline Repairer played the same way; prints each one's newest-frame r-ADE and its median
latency a frame.
"""

import argparse
import time

import numpy as np
import torch

import posefix
from posefix import Repairer, Stream
from posefix.corrupt import corrupt
from posefix.demo import sample_path
from posefix.metrics import r_ade

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--input", default=str(sample_path()), help="a complete .npz sequence (default: the bundled sample)")
parser.add_argument("--model", default="cmu25", help="a skeleton name (its stream model plays) or a Repairer's name or folder")
args = parser.parse_args()
torch.set_num_threads(2)

sequence = posefix.load(args.input)
truth = sequence.positions
occluded = corrupt(truth, "leg-arm", 0, sequence.skeleton)  # NaN where the joints are hidden
streams = {"stream model": Stream.from_pretrained(args.model), "offline model": Stream(Repairer.from_pretrained(args.model))}
# Scored once both streams hold a full window, as streams that have run a while.
held = slice(max(stream.window for stream in streams.values()), None)

for name, stream in streams.items():
    newest, latency = [], []
    for frame in occluded.positions:
        start = time.perf_counter()
        newest.append(stream.push(frame).position)
        latency.append(time.perf_counter() - start)
    error = r_ade(np.stack(newest)[held], truth[held], ~occluded.mask[held])
    print(f"{name:>14} ({stream.window}-frame window): newest-frame r-ADE {error:5.1f} mm, "
          f"median {1000 * np.median(latency):.1f} ms a frame")
