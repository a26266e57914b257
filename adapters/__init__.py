"""Predictors for ``Pipeline``: simple baselines, shims around frozen HRI/PGBIG models, any callable.

Imported as ``posefix.adapters``.
"""

from posefix.adapters.baselines import ConstantVelocity, ZeroVelocity
from posefix.adapters.checkpoints import load_official_checkpoint
from posefix.adapters.frozen import cuda_calls_to
from posefix.adapters.hri import HRIAdapter, hri_forecast
from posefix.adapters.pgbig import PGBIGAdapter, pgbig_forecast
from posefix.adapters.wrap import BUILTIN, CallablePredictor, load_predictor

__all__ = [
    "BUILTIN", "CallablePredictor", "ConstantVelocity", "HRIAdapter", "PGBIGAdapter", "ZeroVelocity",
    "cuda_calls_to", "hri_forecast", "load_official_checkpoint", "load_predictor", "pgbig_forecast",
]
