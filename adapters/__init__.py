"""Predictors for ``Pipeline``: simple baselines and a wrapper for any callable.

Imported as ``posefix.adapters``.
"""

from posefix.adapters.baselines import ConstantVelocity, ZeroVelocity
from posefix.adapters.wrap import BUILTIN, CallablePredictor, load_predictor

__all__ = ["BUILTIN", "CallablePredictor", "ConstantVelocity", "ZeroVelocity", "load_predictor"]
