"""Make your own frozen forecaster robust to missing joints with posefix, in a few lines.

    python examples/wrap_your_model.py
"""

import torch
from _common import mpjpe_1s, occluded_sample

from posefix import Pipeline, Repairer
from posefix.adapters import CallablePredictor
from posefix.baselines import ZeroFill
from posefix.metrics import r_ade


def my_forecaster(observed: torch.Tensor, horizon: int) -> torch.Tensor:
    """Your model: any function of (B, O, J, 3) mm -> (B, horizon, J, 3) mm. Here: hold the last pose."""
    return observed[:, -1:].repeat(1, horizon, 1, 1)


predictor = CallablePredictor(my_forecaster, skeleton="cmu25", fps=25, observed_frames=10)
torch.manual_seed(0)  # the Repairer draws samples: a fixed seed prints the same numbers on every run
clean, occluded, mask, future = occluded_sample("leg-arm")

raw = Pipeline(pre=ZeroFill(), predictor=predictor)(occluded, horizon=25)
robust = Pipeline(pre=Repairer.from_pretrained("cmu25"), predictor=predictor)(occluded, horizon=25)
reference = Pipeline(predictor=predictor)(clean, horizon=25)

print(f"repair r-ADE: {r_ade(robust.repaired, clean, ~mask):.1f} mm")
print(f"MPJPE at 1 s: clean input {mpjpe_1s(reference.forecast, future):.1f} mm, "
      f"occluded input {mpjpe_1s(raw.forecast, future):.1f} mm, occluded + Repairer {mpjpe_1s(robust.forecast, future):.1f} mm")
