"""posefix: make any frozen 3D human-pose forecaster work on occluded, noisy observations.

>>> import posefix
>>> seq = posefix.load("walk.npz")                       # NaN marks a missing joint
>>> pipe = posefix.Pipeline(pre=posefix.Repairer.from_pretrained("cmu25"),
...                         predictor=posefix.adapters.ZeroVelocity("cmu25"))
>>> out = pipe(seq, horizon=25)                          # out.repaired, out.forecast
"""

from posefix import adapters
from posefix.baselines import LinearInterpolation, PCACompletion
from posefix.smoothing import OneEuro, SavitzkyGolay
from posefix.dropin import dropin
from posefix.errors import PosefixError, PosefixInputError, PosefixWeightsError
from posefix.io import load, read_expmap, save
from posefix.models import TCD, Refiner, Repairer
from posefix.pipeline import Pipeline, PipelineResult
from posefix.sequence import Sequence
from posefix.stages import Predictor, RefineStage, RepairResult, RepairStage
from posefix.stream import Stream, StreamFrame

__version__ = "0.1.0"

__all__ = [
    "LinearInterpolation", "OneEuro", "PCACompletion", "Pipeline", "PipelineResult", "PosefixError", "PosefixInputError",
    "PosefixWeightsError", "Predictor", "RefineStage", "Refiner", "Repairer", "RepairResult", "RepairStage", "SavitzkyGolay", "Sequence", "Stream",
    "StreamFrame", "TCD",
    "adapters", "dropin", "load", "read_expmap", "save",
]
