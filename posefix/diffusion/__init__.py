"""The diffusion engine: schedule, samplers and denoiser networks, each its own object."""

from posefix.diffusion.networks import NetworkConfig, build_network, reference_config
from posefix.diffusion.samplers import DDIMSampler, DDPMSampler, make_sampler
from posefix.diffusion.schedule import CosineSchedule

__all__ = ["CosineSchedule", "DDIMSampler", "DDPMSampler", "NetworkConfig", "build_network", "make_sampler", "reference_config"]
