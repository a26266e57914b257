"""``posefix.dropin``: the user's model, called exactly as before, but robust to missing joints.

>>> robust = posefix.dropin(my_hri_model.eval(), kind="hri", pre=Repairer.from_pretrained("cmu25"))
>>> out = robust(src, output_n=10, input_n=50, itera=3)   # src may carry NaN for missing joints
"""

from __future__ import annotations

import numpy as np
import torch

from posefix import skeletons
from posefix.adapters.frozen import literature_units_and_rate, on_model_device
from posefix.adapters.hri import hri_forecast, hri_with_forecast
from posefix.adapters.pgbig import pgbig_forecast
from posefix.errors import PosefixInputError
from posefix.stages import RefineStage, RepairStage

_SKELETON_OF_FEATURES = {66: "h36m22", 75: "cmu25", 51: "h36m17"}


class DropIn:
    """Calls the wrapped model with the same arguments and returns its output unchanged in layout.

    Before the call the observed frames of ``src`` (B, T, F) are repaired by ``pre`` wherever
    they hold NaN; after it, the forecast rows are refined by ``post`` (if given) in place.
    The model runs as the user left it (call ``.eval()`` first, as the official evaluation
    scripts do); with ``map_cuda`` its ``.cuda()`` calls land on its own device (a CPU too).
    ``mm_per_unit`` and ``fps`` default to the data the literature trains such models on
    (``posefix.adapters.frozen.literature_units_and_rate``: CMU code units at 60 fps, Human3.6M
    mm at 25 fps); the repair stage is told that rate.
    """

    def __init__(self, model: torch.nn.Module, kind: str, *, pre: RepairStage | None = None,
                 post: RefineStage | None = None, skeleton: str | None = None, mm_per_unit: float | None = None,
                 fps: float | None = None, map_cuda: bool = True):
        if kind not in ("hri", "pgbig"):
            raise PosefixInputError(f"kind must be 'hri' or 'pgbig', got {kind!r}")
        if pre is None and post is None:
            raise PosefixInputError("dropin needs a pre (repair) or post (refine) stage; otherwise call the model itself")
        if skeleton is not None:
            skeletons.get(skeleton)
        self.model, self.kind, self.pre, self.post = model, kind, pre, post
        self.skeleton, self.map_cuda = skeleton, bool(map_cuda)
        self._mm_per_unit, self._fps = mm_per_unit, fps
        if skeleton is not None:
            self._check_stages(skeleton)

    def __getattr__(self, name):
        # Anything else (eval, parameters, to, ...) is the model's own.
        return getattr(self.model, name)

    def units_and_rate(self, skeleton: str) -> tuple[float, float]:
        """(mm per model unit, frames per second) the model's inputs are in."""
        default_unit, default_fps = literature_units_and_rate(skeleton)
        return float(self._mm_per_unit or default_unit), float(self._fps or default_fps)

    def _check_stages(self, skeleton: str) -> None:
        _, fps = self.units_and_rate(skeleton)
        for stage in (self.pre, self.post):
            if stage is None:
                continue
            if stage.skeleton is not None and stage.skeleton != skeleton:
                raise PosefixInputError(f"{type(stage).__name__} works on {stage.skeleton!r}, the model on {skeleton!r}")
        if self.post is not None and self.post.fps is not None and abs(self.post.fps - fps) > 1e-6:
            raise PosefixInputError(
                f"the refine stage works at {self.post.fps:g} fps but the model's frames are {fps:g} fps apart; "
                f"pass fps=... if the model runs at another rate, or use a refine stage trained at {fps:g} fps"
            )

    def _skeleton_for(self, features: int) -> str:
        name = self.skeleton or _SKELETON_OF_FEATURES.get(features)
        if name is None or 3 * skeletons.get(name).num_joints != features:
            raise PosefixInputError(f"cannot tell the skeleton of {features} features a frame; pass skeleton=...")
        if self.skeleton is None:
            self._check_stages(name)
        return name

    def _to_mm(self, features: torch.Tensor, unit: float) -> np.ndarray:
        b, t, f = features.shape
        return features.detach().cpu().numpy().reshape(b, t, f // 3, 3) * unit

    def _repair(self, src: torch.Tensor, observed_frames: int) -> torch.Tensor:
        if self.pre is None or not torch.isnan(src).any():
            return src
        b, t, f = src.shape
        unit, fps = self.units_and_rate(self._skeleton_for(f))
        repaired = self.pre.repair(self._to_mm(src[:, :observed_frames], unit), fps=fps).positions / unit
        out = src.clone()
        out[:, :observed_frames] = torch.from_numpy(np.asarray(repaired, np.float32).reshape(b, observed_frames, f)).to(src)
        return out

    def __call__(self, src: torch.Tensor, *args, **kwargs):
        # HRI reads its input_n argument (second after src); PGBIG its own options.
        if self.kind == "hri":
            input_n = kwargs.get("input_n", args[1] if len(args) > 1 else 50)
        else:
            input_n = getattr(self.model, "input_n", 10)
        src = self._repair(src, min(input_n, src.shape[1]))
        with on_model_device(self.model, self.map_cuda):
            out = self.model(src, *args, **kwargs)
        if self.post is not None:
            out = self._refine(src, out, input_n)
        return out

    def _refine(self, src, out, input_n):
        f = src.shape[2]
        unit, fps = self.units_and_rate(self._skeleton_for(f))
        observed = self._to_mm(src[:, :input_n], unit)

        def refined(forecast: torch.Tensor) -> torch.Tensor:
            positions = self.post.refine(observed, self._to_mm(forecast, unit), fps=fps).positions / unit
            return torch.from_numpy(np.asarray(positions, np.float32).reshape(forecast.shape))

        if self.kind == "pgbig":
            final = out[0].clone()
            final[:, input_n:] = refined(pgbig_forecast(out, input_n, out[0].shape[1] - input_n)).to(final)
            return (final, *out[1:])
        kernel = getattr(self.model, "kernel_size", 10)
        return hri_with_forecast(out, refined(hri_forecast(out, kernel)), kernel)


def dropin(model: torch.nn.Module, kind: str, *, pre: RepairStage | None = None, post: RefineStage | None = None,
           skeleton: str | None = None, mm_per_unit: float | None = None, fps: float | None = None,
           map_cuda: bool = True) -> DropIn:
    """Wrap ``model`` so an existing evaluation script can call it unchanged on inputs with NaN."""
    return DropIn(model, kind, pre=pre, post=post, skeleton=skeleton, mm_per_unit=mm_per_unit, fps=fps, map_cuda=map_cuda)
