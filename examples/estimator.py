"""3D pose estimator output in, repaired motion out: a sequence as VideoPose3D's demo writes it, through the commands.

VideoPose3D's demo (`run.py ... --viz-export out.npy`) saves (frames, 17, 3) in metres, in the Human3.6M joint
order, turned from its camera into a z-up world (its `camera_to_world` with a fixed quaternion) and lifted so the
lowest joint is on the floor; its poses jitter from frame to frame. No estimator runs here: real Human3.6M motion
(S11, never trained on) is seen from a camera, written that way, and given estimator-like jitter and a few
outlier jumps, so the truth is known. Then, as a user would:

    posefix convert est.npy --from h36m17 --units m --up z --fps 50 -o est.npz
    posefix repair est.npz --denoise --drop-outliers --model h36m17 -o est.repaired.npz
    posefix plot est.repaired.npz -o est.png

    python examples/estimator.py --data data/h36m [--out runs/estimator] [--picture docs/estimator.png]
"""

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import posefix
from posefix.corrupt import corrupt
from posefix.io.dataset import find_h36m_root
from posefix.io.keypoints import UP_AXES
from posefix.metrics import acceleration_error, joint_errors
from posefix.skeletons import get

# VideoPose3D's demo turns its camera frame into a z-up world with this quaternion (w, x, y, z).
VIDEOPOSE3D_ROT = (0.1407056450843811, -0.1500701755285263, -0.755240797996521, 0.6223280429840088)

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--data", help="Human3.6M exp-map folder with S11/ (default: $POSEFIX_H36M or ./data/h36m)")
parser.add_argument("--model", default="h36m17", help="the h36m17 Repairer (shipped name or folder)")
parser.add_argument("--out", default="runs/estimator", help="folder for the files the commands write")
parser.add_argument("--picture", help="also draw the repaired sequence here (.png)")
args = parser.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

root = find_h36m_root(args.data, subjects=("S11",))
truth = posefix.read_expmap(root / "S11" / "walking_1.txt", fps=50.0, skeleton="h36m17").positions[:500].astype(np.float64)

# Seen from a camera 4 m away (y down, looking along z), then the demo's camera-to-world turn, metres, on the floor.
camera = Rotation.from_euler("xyz", [180 + 10, 35, 0], degrees=True)
in_camera = camera.apply(truth.reshape(-1, 3)).reshape(truth.shape) + np.array([0.0, 0.0, 4000.0])
w, x, y, z = VIDEOPOSE3D_ROT
world = Rotation.from_quat([x, y, z, w]).apply(in_camera.reshape(-1, 3)).reshape(truth.shape)
estimate = corrupt(world, "estimator", 0, "h36m17").positions  # jitter, jumps, and 10% of joints lost (NaN)
estimate = estimate - np.array([0.0, 0.0, np.nanmin(estimate[..., 2])])
np.save(out / "est.npy", (estimate / 1000.0).astype(np.float32))


def run(*command):
    done = subprocess.run([sys.executable, "-m", "posefix.cli", *map(str, command)], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"posefix {' '.join(map(str, command))} failed:\n{done.stderr}")
    return done.stdout + done.stderr


run("convert", out / "est.npy", "--from", "h36m17", "--units", "m", "--up", "z", "--fps", "50", "-o", out / "est.npz")
log = run("repair", out / "est.npz", "--denoise", "--drop-outliers", "--model", args.model, "-o", out / "est.repaired.npz")
if args.picture:
    run("plot", out / "est.repaired.npz", "-o", args.picture, "--panels", "6")

converted, repaired = posefix.load(out / "est.npz"), posefix.load(out / "est.repaired.npz")
seen = np.where(converted.mask[..., None], converted.positions, np.nan).astype(np.float64)
# The truth in the converted file's axes: root-relative, z up turned to y up as `convert --up z` turns it.
target = (world - world[:, :1]) @ UP_AXES["z"].T
bones = get("h36m17").parents


def bone_spread(positions):
    lengths = [np.linalg.norm(positions[:, j] - positions[:, p], axis=-1) for j, p in enumerate(bones) if p >= 0]
    return float(np.mean([np.nanstd(length) for length in lengths]))


def jerkiness(positions):
    return float(np.nanmean(np.linalg.norm(np.diff(positions, 2, axis=0), axis=-1)))


flagged = int(posefix.load(out / "est.repaired.npz").extras["outliers"].sum())
print(f"{len(seen)} frames at 50 fps; {flagged} outlier joints flagged and repaired as missing")
print(f"{'':>22} {'MPJPE':>7} {'accel. error':>13} {'|accel.|':>9} {'bone std':>9} {'largest error':>14}")
for name, positions in (("estimator output", seen), ("repaired (--denoise)", repaired.positions.astype(np.float64)),
                        ("truth", target)):
    errors = joint_errors(positions, target)
    seen_there = ~np.isnan(positions[..., 0])
    print(f"{name:>22} {np.nanmean(errors):7.1f} {acceleration_error(np.nan_to_num(positions), target, seen_there):13.2f} "
          f"{jerkiness(positions):9.2f} {bone_spread(positions):9.1f} {np.nanmax(errors):14.1f}")
print(f"(mm, over the joints each row has; accel. in mm/frame^2; bone std: the spread of each bone's length over the "
      f"frames; repaired output finite: {bool(np.isfinite(repaired.positions).all())}; r-ADE of the joints the "
      f"estimator lost: {np.nanmean(joint_errors(repaired.positions, target)[~converted.mask]):.1f})")
