"""posefix: make any frozen 3D human-pose forecaster work on occluded, noisy observations.

>>> import posefix
>>> seq = posefix.load("walk.npz")                       # NaN marks a missing joint
>>> pipe = posefix.Pipeline(pre=posefix.Repairer.from_pretrained("cmu25"),
...                         predictor=posefix.adapters.ZeroVelocity("cmu25"))
>>> out = pipe(seq, horizon=25)                          # out.repaired, out.forecast
"""

import importlib

# Names are imported on first use, so that `posefix --help` and light modules do not wait for torch.
_EXPORTS = {
    "LinearInterpolation": "posefix.baselines", "PCACompletion": "posefix.baselines",
    "OneEuro": "posefix.smoothing", "SavitzkyGolay": "posefix.smoothing", "dropin": "posefix.dropin",
    "PosefixError": "posefix.errors", "PosefixInputError": "posefix.errors", "PosefixWeightsError": "posefix.errors",
    "load": "posefix.io", "read_expmap": "posefix.io", "save": "posefix.io",
    "TCD": "posefix.models", "Refiner": "posefix.models", "Repairer": "posefix.models",
    "Pipeline": "posefix.pipeline", "PipelineResult": "posefix.pipeline", "Sequence": "posefix.sequence",
    "Predictor": "posefix.stages", "RefineStage": "posefix.stages", "RepairResult": "posefix.stages",
    "RepairStage": "posefix.stages", "Stream": "posefix.stream", "StreamFrame": "posefix.stream",
}

__version__ = "0.1.0"

__all__ = [
    "LinearInterpolation", "OneEuro", "PCACompletion", "Pipeline", "PipelineResult", "PosefixError", "PosefixInputError",
    "PosefixWeightsError", "Predictor", "RefineStage", "Refiner", "Repairer", "RepairResult", "RepairStage", "SavitzkyGolay", "Sequence", "Stream",
    "StreamFrame", "TCD",
    "adapters", "dropin", "load", "read_expmap", "save",
]


def __getattr__(name: str):
    if name == "adapters":
        return importlib.import_module("posefix.adapters")
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'posefix' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
