"""Predictors for ``Pipeline``: simple baselines, shims around frozen HRI/PGBIG models, any callable.

Imported as ``posefix.adapters``.
"""

from posefix.adapters.baselines import ConstantVelocity, ZeroVelocity
from posefix.adapters.checkpoints import load_official_checkpoint
from posefix.adapters.hri import HRIAdapter
from posefix.adapters.pgbig import PGBIGAdapter
from posefix.adapters.wrap import BUILTIN, CallablePredictor, load_predictor

__all__ = [
    "BUILTIN", "CallablePredictor", "ConstantVelocity", "HRIAdapter", "PGBIGAdapter", "ZeroVelocity",
    "load_official_checkpoint", "load_predictor",
]
