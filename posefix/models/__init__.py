"""Models built on the diffusion engine."""

from posefix.models.repairer import Repairer, RepairerConfig

__all__ = ["Repairer", "RepairerConfig"]
