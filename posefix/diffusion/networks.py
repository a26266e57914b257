"""Denoiser networks: they map a noisy residual and its condition to a velocity (v) estimate.

Inputs, per frame and joint: the noisy value ``x_t`` (3), the first guess
(3, normalised), the observation mask (1) and the confidence (1).

- ``FrameDenoiser`` (the shipped Repairers and Refiners): one token per frame
  holding every joint. Each residual layer attends across the frames
  (temporal) and then mixes the joints with an MLP (spatial), each modulated
  by the diffusion step; a few dozen frame tokens keep attention cheap.
- ``MixerDenoiser``: one token per joint holding its whole trajectory, mixed
  along time within a joint's token and then across joints, both as MLPs.
- ``ReferenceDenoiser``: the seed paper's network (one token per coordinate and
  frame, residual layers of a temporal then a spatial transformer), kept to
  time it beside the shipped design.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

IN_CHANNELS = 8  # x_t (3) + guess (3) + mask (1) + confidence (1)
STEP_DIM = 128  # size of the diffusion-step embedding that modulates every layer


class NetworkConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: str = Field("mixer", description="'frames' (shipped), 'mixer', or 'reference' (the paper's network)")
    frames: int = Field(50, ge=1)
    joints: int = Field(25, ge=1)
    width: int = Field(256, ge=1)
    depth: int = Field(8, ge=1)
    heads: int = Field(8, ge=1)  # attention heads (frames, reference)
    expansion: int = Field(2, ge=1)


def step_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    angles = t.float()[:, None] * _frequencies(dim, t.device)[None]
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


@functools.lru_cache(maxsize=None)
def _frequencies(dim: int, device: torch.device) -> torch.Tensor:
    half = dim // 2
    with torch.inference_mode(False):  # a plain tensor, whichever mode first asks for it
        return torch.exp(-math.log(10000.0) * torch.arange(half, device=device) / half)


class _Modulated(nn.Module):
    """Pre-norm residual branch whose norm output is scaled and shifted by the step embedding."""

    def __init__(self, width: int, branch: nn.Module, step_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.film = nn.Linear(step_dim, 2 * width)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)
        self.branch = branch

    def modulation(self, step: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(1 + scale, shift), each (B, 1, width), for the step embedding (B, STEP_DIM)."""
        scale, shift = self.film(step)[:, None].chunk(2, dim=-1)
        return 1 + scale, shift

    def forward(self, x: torch.Tensor, modulation: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        gain, shift = modulation
        return x + self.branch(self.norm(x) * gain + shift)


class _StepModulated(nn.Module):
    """A stack of ``temporal`` and ``spatial`` branches modulated by the diffusion step through ``step_mlp``.

    Out of training (no gradient, no autocast) a step's modulations are computed once and kept: they depend on the
    step and the weights only, and at batch 1 their two dozen small products are a tenth of a forward pass. A kept
    entry is not used once a weight it was made from has changed in place (an optimiser step, a load)."""

    temporal: nn.ModuleList
    spatial: nn.ModuleList
    step_mlp: nn.Module

    def modulations(self, t: torch.Tensor) -> list:
        """For each layer, the temporal and the spatial branch's (1 + scale, shift) at diffusion steps t (B,)."""
        if torch.is_grad_enabled() or torch.is_autocast_enabled(t.device.type) or t.numel() == 0 or not bool((t == t[0]).all()):
            return self._modulations(t)
        weights = [*self.step_mlp.parameters()] + [p for branch in (*self.temporal, *self.spatial)
                                                   for p in (branch.film.weight, branch.film.bias)]
        if any(p.is_inference() for p in weights):  # made under inference_mode: no version counter to watch
            return self._modulations(t)
        key = (int(t[0]), t.device, tuple((p.data_ptr(), p._version) for p in weights))
        cache = self.__dict__.setdefault("_modulation_cache", {})
        kept = cache.get(key)
        if kept is None:
            if len(cache) >= 64:  # stale entries, or more steps than any sampler calls
                cache.clear()
            kept = cache[key] = self._modulations(t[:1])  # (1, 1, width) each: broadcast over the batch
        return kept

    def _modulations(self, t: torch.Tensor) -> list:
        step = self.step_mlp(step_embedding(t, STEP_DIM))
        return [(temporal.modulation(step), spatial.modulation(step)) for temporal, spatial in zip(self.temporal, self.spatial)]


def _step_mlp() -> nn.Module:
    return nn.Sequential(nn.Linear(STEP_DIM, STEP_DIM), nn.SiLU(), nn.Linear(STEP_DIM, STEP_DIM))


def _feature_mlp(width: int, expansion: int) -> nn.Module:
    return nn.Sequential(nn.Linear(width, width * expansion), nn.GELU(), nn.Linear(width * expansion, width))


def _zero_linear(width: int, out: int) -> nn.Linear:
    """Zero output layer: an untrained network predicts v = 0, i.e. it keeps the first guess."""
    layer = nn.Linear(width, out)
    nn.init.zeros_(layer.weight)
    nn.init.zeros_(layer.bias)
    return layer


class _JointMix(nn.Module):
    """MLP across the joint axis of (B, J, D) tokens."""

    def __init__(self, joints: int, expansion: int):
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(joints, joints * expansion), nn.GELU(), nn.Linear(joints * expansion, joints))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x.transpose(1, 2)).transpose(1, 2)


class MixerDenoiser(_StepModulated):
    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        d, t, j = config.width, config.frames, config.joints
        self.embed = nn.Linear(t * IN_CHANNELS, d)
        self.joint_embedding = nn.Parameter(torch.zeros(j, d))
        self.step_mlp = _step_mlp()
        self.temporal = nn.ModuleList(_Modulated(d, _feature_mlp(d, config.expansion), STEP_DIM) for _ in range(config.depth))
        self.spatial = nn.ModuleList(_Modulated(d, _JointMix(j, config.expansion), STEP_DIM) for _ in range(config.depth))
        self.out_norm = nn.LayerNorm(d)
        self.out = _zero_linear(d, t * 3)

    def forward(self, inputs: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """inputs (B, T, J, 8), t (B,) -> v (B, T, J, 3)."""
        b, frames, joints, _ = inputs.shape
        tokens = self.embed(inputs.permute(0, 2, 1, 3).reshape(b, joints, frames * IN_CHANNELS)) + self.joint_embedding
        for temporal, spatial, (at_temporal, at_spatial) in zip(self.temporal, self.spatial, self.modulations(t)):
            tokens = spatial(temporal(tokens, at_temporal), at_spatial)
        out = self.out(self.out_norm(tokens)).reshape(b, joints, frames, 3)
        return out.permute(0, 2, 1, 3)


class _TemporalAttention(nn.Module):
    """Self-attention across the frame tokens of (B, T, D); the weights are nn.MultiheadAttention's, the product is
    written out: over a few dozen frames it equals the fused kernel, whose bfloat16 backward on CPU takes about as
    long as the rest of a training step together."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.attention = nn.MultiheadAttention(width, heads, batch_first=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.attention
        b, n, d = x.shape
        heads = a.num_heads
        q, k, v = F.linear(x, a.in_proj_weight, a.in_proj_bias).view(b, n, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
        weights = torch.softmax((q @ k.transpose(-1, -2)) * (d // heads) ** -0.5, dim=-1)
        return a.out_proj((weights @ v).transpose(1, 2).reshape(b, n, d))


class FrameDenoiser(_StepModulated):
    """One token per frame holding every joint: temporal attention, then an MLP across joints."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        d, t, j = config.width, config.frames, config.joints
        self.embed = nn.Linear(j * IN_CHANNELS, d)
        self.frame_embedding = nn.Parameter(torch.randn(t, d) * 0.02)
        self.step_mlp = _step_mlp()
        self.temporal = nn.ModuleList(_Modulated(d, _TemporalAttention(d, config.heads), STEP_DIM) for _ in range(config.depth))
        self.spatial = nn.ModuleList(_Modulated(d, _feature_mlp(d, config.expansion), STEP_DIM) for _ in range(config.depth))
        self.out_norm = nn.LayerNorm(d)
        self.out = _zero_linear(d, j * 3)

    def forward(self, inputs: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        b, frames, joints, _ = inputs.shape
        tokens = self.embed(inputs.reshape(b, frames, joints * IN_CHANNELS)) + self.frame_embedding
        for temporal, spatial, (at_temporal, at_spatial) in zip(self.temporal, self.spatial, self.modulations(t)):
            tokens = spatial(temporal(tokens, at_temporal), at_spatial)
        return self.out(self.out_norm(tokens)).reshape(b, frames, joints, 3)


class ReferenceDenoiser(nn.Module):
    """The paper's denoiser: tokens per (frame, coordinate), temporal then spatial transformer per layer."""

    def __init__(self, config: NetworkConfig):
        super().__init__()
        self.config = config
        c = config.width
        self.embed = nn.Linear(3, c)  # per coordinate: x_t, guess, mask
        self.step_mlp = nn.Sequential(nn.Linear(c, c), nn.SiLU(), nn.Linear(c, c))
        layer = lambda: nn.TransformerEncoderLayer(c, config.heads, dim_feedforward=c, batch_first=True)  # noqa: E731
        self.temporal = nn.ModuleList(layer() for _ in range(config.depth))
        self.spatial = nn.ModuleList(layer() for _ in range(config.depth))
        self.out = nn.Linear(c, 1)

    def forward(self, inputs: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        b, frames, joints, _ = inputs.shape
        k = joints * 3
        per_coord = torch.stack([inputs[..., 0:3], inputs[..., 3:6], inputs[..., 6:7].expand(-1, -1, -1, 3)], dim=-1)
        x = self.embed(per_coord.reshape(b, frames, k, 3))  # (B, T, K, C)
        step = self.step_mlp(step_embedding(t, self.config.width))[:, None, None]
        for temporal, spatial in zip(self.temporal, self.spatial):
            x = x + step
            x = temporal(x.permute(0, 2, 1, 3).reshape(b * k, frames, -1)).reshape(b, k, frames, -1).permute(0, 2, 1, 3)
            x = spatial(x.reshape(b * frames, k, -1)).reshape(b, frames, k, -1)
        return self.out(x).reshape(b, frames, joints, 3)


def resize_frames(state: dict[str, torch.Tensor], frames: int) -> dict[str, torch.Tensor]:
    """A frames network's weights for a window of another length: the per-frame embedding is cut,
    or extended by repeating its last row (new frames start like the last old one; training
    tells them apart). Everything else is independent of the window length."""
    state = dict(state)
    table = state["frame_embedding"]
    if frames <= len(table):
        state["frame_embedding"] = table[:frames].clone()
    else:
        state["frame_embedding"] = torch.cat([table, table[-1:].expand(frames - len(table), -1)]).clone()
    return state


def grow_depth(network: nn.Module, state: dict[str, torch.Tensor]) -> None:
    """Load a shallower network's weights into the first layers of ``network`` (same kind and width)
    and make its extra layers identity maps: each extra residual branch gets a zero output layer, so
    the deeper network starts out computing what the shallower one did and training only has to
    find what the extra layers add."""
    own = network.state_dict()
    misfits = [key for key, value in state.items() if key not in own or own[key].shape != value.shape]
    if misfits:
        raise ValueError(f"the weights do not fit the first layers of this network ({len(misfits)} tensors differ, "
                         f"e.g. {misfits[0]!r}): grow only a network of the same kind and width")
    old_depth = 1 + max(int(key.split(".")[1]) for key in state if key.startswith("temporal."))
    extra = [layer for layers in (network.temporal, network.spatial) for layer in list(layers)[old_depth:]]
    if not all(isinstance(layer, _Modulated) for layer in extra):
        raise ValueError(f"only mixer and frames networks can be grown, not a {type(network).__name__}")
    network.load_state_dict({**own, **state})
    for layer in extra:
        last = [module for module in layer.branch.modules() if isinstance(module, nn.Linear)][-1]
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)


def build_network(config: NetworkConfig) -> nn.Module:
    if config.kind == "mixer":
        return MixerDenoiser(config)
    if config.kind == "frames":
        return FrameDenoiser(config)
    if config.kind == "reference":
        return ReferenceDenoiser(config)
    raise ValueError(f"unknown network kind {config.kind!r}; choose 'frames', 'mixer' or 'reference'")


def reference_config(frames: int = 50, joints: int = 25) -> NetworkConfig:
    """The seed paper's network: 12 layers, 64 channels, 8 heads, one token per coordinate."""
    return NetworkConfig(kind="reference", frames=frames, joints=joints, width=64, depth=12, heads=8)
