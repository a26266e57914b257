"""Wrap a frozen PGBIG model: it reads 10 frames, so repairing them matters.

    python examples/pgbig.py                                 # with a stand-in model
    python examples/pgbig.py --model-code PATH/PGBIG --checkpoint ckpt_best.pth.tar --trust-checkpoint

With --model-code, PATH must hold the user's copy of the PGBIG code (model/stage_4.py), unmodified; the model
is built for CMU-25 with the official options and cuda_idx='cpu', and put in eval mode, as PGBIG's own
evaluation does.
"""

import argparse
import sys

import torch
from _common import mpjpe_1s, occluded_sample

from posefix import LinearInterpolation, Pipeline, Repairer
from posefix.adapters import PGBIGAdapter, load_official_checkpoint
from posefix.baselines import ZeroFill
from posefix.metrics import r_ade
from posefix.testing import MultiStageModelStandIn, pgbig_options

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--model-code", help="folder with the PGBIG code (model/stage_4.py)")
parser.add_argument("--checkpoint", help="ckpt_best.pth.tar of that model")
parser.add_argument("--trust-checkpoint", action="store_true", help="allow unpickling the checkpoint (it can run code)")
args = parser.parse_args()
torch.manual_seed(0)  # the Repairer draws samples: a fixed seed prints the same numbers on every run

if args.model_code:
    sys.path.insert(0, args.model_code)
    from model.stage_4 import MultiStageModel  # the user's own copy

    net = MultiStageModel(pgbig_options(in_features=75, cuda_idx="cpu"))
    if args.checkpoint:
        load_official_checkpoint(net, args.checkpoint, trust_pickle=args.trust_checkpoint)
else:
    net = MultiStageModelStandIn(pgbig_options(in_features=75))
net.eval()  # BatchNorm and dropout in inference mode, as PGBIG's evaluation script runs it

clean, occluded, mask, future = occluded_sample("leg-arm")
# The bundled sample is at 25 fps (official CMU checkpoints were trained at 60: resample with posefix.io.resample
# for those). The official code works in the literature's CMU code units (the adapter's default); the stand-in in mm.
predictor = PGBIGAdapter(net, "cmu25", mm_per_unit=None if args.model_code else 1.0, fps=25.0)
reference = Pipeline(predictor=predictor)(clean, horizon=25).forecast
print(f"PGBIG MPJPE at 1 s, clean input: {mpjpe_1s(reference, future):.1f} mm")
for name, pre in [("missing = 0", ZeroFill()), ("linear interpolation", LinearInterpolation()),
                  ("Repairer", Repairer.from_pretrained("cmu25"))]:
    out = Pipeline(pre=pre, predictor=predictor)(occluded, horizon=25)
    print(f"{name:>22}: r-ADE {r_ade(out.repaired, clean, ~mask):6.1f} mm, MPJPE at 1 s {mpjpe_1s(out.forecast, future):6.1f} mm")
