"""What every shim around a user's frozen ``nn.Module`` shares.

The shim converts canonical (B, O, J, 3) millimetre tensors to the model's
flattened layout (feature ``3*j + c``, kept joints in ascending order) and
units, runs the model in eval mode without gradients on the model's own
device, and leaves the model's training mode and ``requires_grad`` flags as
the user had them. Code that calls ``Tensor.cuda()`` inside its forward (HRI's
does) runs on the model's own device, a CPU included (``cuda_calls_to``).
"""

from __future__ import annotations

from contextlib import contextmanager, nullcontext

import numpy as np
import torch

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.skeletons import CMU_CODE_UNIT_MM
from posefix.validate import check_fps


def literature_units_and_rate(skeleton: str) -> tuple[float, float]:
    """(mm per model unit, frames per second) of the forecasting literature's data for a skeleton.

    CMU models are trained on code units (0.806 mm) at 60 Hz (120 Hz files down-sampled by 2);
    Human3.6M models on mm at 25 Hz.
    """
    full = skeletons.get(skeleton).full
    return (CMU_CODE_UNIT_MM, 60.0) if full == "cmu38" else (1.0, 25.0)


@contextmanager
def frozen(model: torch.nn.Module):
    """Eval mode and no gradients for the call; the user's mode and flags come back afterwards."""
    was_training = model.training
    flags = [p.requires_grad for p in model.parameters()]
    model.eval()
    try:
        with torch.inference_mode():
            yield
    finally:
        model.train(was_training)
        for p, flag in zip(model.parameters(), flags):
            p.requires_grad_(flag)


@contextmanager
def cuda_calls_to(device: torch.device | str):
    """Inside the block, ``Tensor.cuda()`` moves a tensor to ``device`` instead of the current GPU.

    Some official forward passes build tensors with a hard-coded ``.cuda()`` (HRI's ``AttModel``
    makes its DCT matrices so), which fails on a machine without a GPU and lands on the wrong GPU
    for a model on another one. Running such a forward inside ``cuda_calls_to(model_device(model))``
    keeps it on the model's device without editing the user's copy of the code; ``Tensor.cuda`` is
    restored on leaving. The replacement is process-wide while the block runs, so other threads
    calling ``.cuda()`` meanwhile are mapped too. Tensors created with ``device="cuda"`` are not.

    >>> with cuda_calls_to("cpu"):
    ...     out = hri_model(src, input_n=50, output_n=10, itera=3)
    """
    target = torch.device(device)
    own = torch.Tensor.__dict__.get("cuda")  # None: inherited from the C base class

    def to_target(self, device=None, non_blocking=False, memory_format=torch.preserve_format):
        return self.to(target, non_blocking=non_blocking, memory_format=memory_format)

    torch.Tensor.cuda = to_target
    try:
        yield
    finally:
        if own is None:
            del torch.Tensor.cuda
        else:
            torch.Tensor.cuda = own


def on_model_device(model: torch.nn.Module, map_cuda: bool = True):
    """``cuda_calls_to`` the model's own device, or nothing when ``map_cuda`` is False."""
    return cuda_calls_to(model_device(model)) if map_cuda else nullcontext()


def model_device(model: torch.nn.Module) -> torch.device:
    parameter = next(model.parameters(), None)
    return parameter.device if parameter is not None else torch.device("cpu")


class FrozenModuleAdapter:
    """Base of the HRI and PGBIG shims: layout, units, device and frozen state."""

    name = "frozen-module"

    def __init__(self, model: torch.nn.Module, skeleton: str, *, in_features: int | None,
                 mm_per_unit: float | None = None, fps: float | None = None, map_cuda: bool = True):
        if not isinstance(model, torch.nn.Module):
            raise PosefixInputError(f"{type(self).__name__} wraps a torch.nn.Module, got {type(model).__name__}")
        skel = skeletons.get(skeleton)
        default_unit, default_fps = literature_units_and_rate(skeleton)
        self.model = model
        self.skeleton = skeleton
        self.mm_per_unit = float(mm_per_unit or default_unit)
        if not (np.isfinite(self.mm_per_unit) and self.mm_per_unit > 0):
            raise PosefixInputError(f"mm_per_unit must be a positive number, got {mm_per_unit!r}")
        self.fps = check_fps(fps if fps is not None else default_fps)
        self.map_cuda = bool(map_cuda)
        expected = 3 * skel.num_joints
        if in_features is not None and in_features != expected:
            raise PosefixInputError(
                f"the wrapped model takes {in_features} features a frame, but skeleton {skeleton!r} has "
                f"{skel.num_joints} joints ({expected} features); pass the skeleton the model was trained on "
                f"(Human3.6M checkpoints: h36m22, 66 features; CMU: cmu25, 75 features)"
            )

    def call_model(self, *args, **kwargs):
        """The wrapped model's forward: frozen, and with ``.cuda()`` calls on its device unless ``map_cuda=False``."""
        with frozen(self.model), on_model_device(self.model, self.map_cuda):
            return self.model(*args, **kwargs)

    def to_model(self, observed: torch.Tensor) -> torch.Tensor:
        """(B, T, J, 3) mm -> (B, T, 3J) in the model's units, on the model's device."""
        b, t, j, _ = observed.shape
        return (observed / self.mm_per_unit).reshape(b, t, j * 3).to(model_device(self.model), torch.float32)

    def from_model(self, features: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """(B, H, 3J) model units -> (B, H, J, 3) mm on the caller's device and dtype."""
        b, h, _ = features.shape
        return (features.reshape(b, h, -1, 3) * self.mm_per_unit).to(like.device, like.dtype)
