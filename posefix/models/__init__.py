"""The shipped models; each registers its kind with posefix.models.base when imported here."""

from posefix.models.forecaster import ForecasterConfig, MLPForecaster
from posefix.models.refiner import Refiner, RefinerConfig, RefineResult
from posefix.models.repairer import Repairer, RepairerConfig
from posefix.models.tcd import TCD, ForecastResult, TCDConfig

__all__ = ["ForecastResult", "ForecasterConfig", "MLPForecaster", "RefineResult", "Refiner", "RefinerConfig", "Repairer",
           "RepairerConfig", "TCD", "TCDConfig"]
