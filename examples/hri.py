"""Wrap a frozen HRI ("History Repeats Itself") model: repair its input, keep its evaluation loop.

    python examples/hri.py                                   # with a stand-in model
    python examples/hri.py --model-code PATH/HisRepItself --checkpoint ckpt_best.pth.tar --trust-checkpoint

With --model-code, PATH must hold the user's copy of the HRI code (model/AttModel.py), unmodified; the model
is built for CMU-25 (in_features 75) and put in eval mode, as HRI's own evaluation does. Its forward builds
tensors with .cuda(): HRIAdapter and dropin map those calls to the model's own device (map_cuda=True, the
default), so it runs on a machine without a GPU.
"""

import argparse
import sys

import numpy as np
import torch
from _common import mpjpe_1s, occluded_sample

import posefix
from posefix import Repairer
from posefix.adapters import HRIAdapter, hri_forecast, load_official_checkpoint
from posefix.metrics import r_ade
from posefix.testing import AttModelStandIn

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
net.eval()  # BatchNorm and dropout in inference mode, as HRI's evaluation script runs it

clean, occluded, mask, future = occluded_sample("leg-arm")
# The bundled sample is at 25 fps (official CMU checkpoints were trained at 60: resample with posefix.io.resample
# for those). The official code works in the literature's CMU code units (the adapter's default); the stand-in in mm.
unit = None if args.model_code else 1.0
predictor = HRIAdapter(net, "cmu25", mm_per_unit=unit, fps=25.0)
repairer = Repairer.from_pretrained("cmu25")
repaired = repairer.repair(occluded).positions
forecast = predictor.predict(torch.from_numpy(repaired[None]), 25)[0].numpy()
print(f"repair r-ADE: {r_ade(repaired, clean, ~mask):.1f} mm")
print(f"HRI MPJPE at 1 s after repair: {mpjpe_1s(forecast, future):.1f} mm")

# The same model inside its own evaluation loop, unchanged, fed NaN for the missing joints:
robust = posefix.dropin(net, kind="hri", pre=repairer, skeleton="cmu25", mm_per_unit=unit, fps=25.0)
src = torch.from_numpy(occluded.reshape(1, 50, 75).astype(np.float32)) / predictor.mm_per_unit  # the model's units
with torch.no_grad():  # as HRI's evaluation loop calls it
    out = robust(src, input_n=50, output_n=10, itera=3)
chronological = hri_forecast(out)[:, :25] * predictor.mm_per_unit
print(f"dropin output {tuple(out.shape)}, finite: {bool(torch.isfinite(out).all())}, "
      f"MPJPE at 1 s {mpjpe_1s(chronological[0].reshape(25, 25, 3).numpy(), future):.1f} mm")
