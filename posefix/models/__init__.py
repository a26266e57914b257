"""Models built on the diffusion engine."""

from posefix.models.refiner import Refiner, RefinerConfig, RefineResult
from posefix.models.repairer import Repairer, RepairerConfig
from posefix.models.tcd import TCD, ForecastResult, TCDConfig

__all__ = ["ForecastResult", "RefineResult", "Refiner", "RefinerConfig", "Repairer", "RepairerConfig", "TCD", "TCDConfig"]
