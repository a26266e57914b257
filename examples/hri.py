"""Wrap a frozen HRI ("History Repeats Itself") model: repair its input, keep its evaluation loop.

    python examples/hri.py                                   # with a stand-in model
    python examples/hri.py --model-code PATH/HisRepItself --checkpoint ckpt_best.pth.tar --trust-checkpoint

With --model-code, PATH must hold the user's copy of the HRI code (model/AttModel.py); the model is built
for CMU-25 (in_features 75) and its CPU-patched forward is used as it is.
"""

import argparse
import sys

import numpy as np
import torch
from _common import mpjpe_1s, occluded_sample
from _standins import AttModelStandIn

import posefix
from posefix import Repairer
from posefix.adapters import HRIAdapter, load_official_checkpoint
from posefix.metrics import r_ade

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--model-code", help="folder with the HRI code (model/AttModel.py)")
parser.add_argument("--checkpoint", help="ckpt_best.pth.tar of that model")
parser.add_argument("--trust-checkpoint", action="store_true", help="allow unpickling the checkpoint (it can run code)")
args = parser.parse_args()
torch.manual_seed(0)  # the Repairer draws samples: a fixed seed prints the same numbers on every run

if args.model_code:
    sys.path.insert(0, args.model_code)
    from model.AttModel import AttModel  # the user's own copy

    net = AttModel(in_features=75, kernel_size=10, d_model=256, num_stage=12, dct_n=20)
    if args.checkpoint:
        load_official_checkpoint(net, args.checkpoint, trust_pickle=args.trust_checkpoint)
else:
    net = AttModelStandIn(in_features=75)

clean, occluded, mask, future = occluded_sample("leg-arm")
# The adapter speaks posefix's units; the stand-in, like our data, is in true millimetres at 25 fps.
predictor = HRIAdapter(net, "cmu25", mm_per_unit=None if args.model_code else 1.0, fps=None if args.model_code else 25.0)
repairer = Repairer.from_pretrained("cmu25")
repaired = repairer.repair(occluded).positions
forecast = predictor.predict(torch.from_numpy(repaired[None]), 25)[0].numpy()
print(f"repair r-ADE: {r_ade(repaired, clean, ~mask):.1f} mm")
print(f"HRI MPJPE at 1 s after repair: {mpjpe_1s(forecast, future):.1f} mm")

# The same model inside its own evaluation loop, unchanged, fed NaN for the missing joints:
robust = posefix.dropin(net, kind="hri", pre=repairer, skeleton="cmu25")
src = torch.from_numpy(occluded.reshape(1, 50, 75).astype(np.float32))
out = robust(src, input_n=50, output_n=10, itera=3)
chronological = out[:, 10:].transpose(1, 2).reshape(1, 30, 75)[:, :25]
print(f"dropin output {tuple(out.shape)}, finite: {bool(torch.isfinite(out).all())}, "
      f"MPJPE at 1 s {mpjpe_1s(chronological[0].reshape(25, 25, 3).numpy(), future):.1f} mm")
