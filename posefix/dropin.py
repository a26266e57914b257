"""``posefix.dropin``: the user's model, called exactly as before, but robust to missing joints.

>>> robust = posefix.dropin(my_hri_model, kind="hri", pre=Repairer.from_pretrained("cmu25"))
>>> out = robust(src, output_n=10, input_n=50, itera=3)   # src may carry NaN for missing joints
"""

from __future__ import annotations

import numpy as np
import torch

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.stages import RefineStage, RepairStage

_SKELETON_OF_FEATURES = {66: "h36m22", 75: "cmu25", 51: "h36m17"}


class DropIn:
    """Calls the wrapped model with the same arguments and returns its output unchanged in layout.

    Before the call the observed frames of ``src`` (B, T, F) are repaired by ``pre`` wherever
    they hold NaN; after it, the forecast rows are refined by ``post`` (if given) in place.
    """

    def __init__(self, model: torch.nn.Module, kind: str, *, pre: RepairStage | None = None,
                 post: RefineStage | None = None, skeleton: str | None = None, mm_per_unit: float = 1.0):
        if kind not in ("hri", "pgbig"):
            raise PosefixInputError(f"kind must be 'hri' or 'pgbig', got {kind!r}")
        if pre is None and post is None:
            raise PosefixInputError("dropin needs a pre (repair) or post (refine) stage; otherwise call the model itself")
        self.model, self.kind, self.pre, self.post = model, kind, pre, post
        self.skeleton = skeleton
        self.mm_per_unit = mm_per_unit

    def __getattr__(self, name):
        # Anything else (eval, parameters, to, ...) is the model's own.
        return getattr(self.model, name)

    def _skeleton_for(self, features: int) -> str:
        name = self.skeleton or _SKELETON_OF_FEATURES.get(features)
        if name is None or 3 * skeletons.get(name).num_joints != features:
            raise PosefixInputError(f"cannot tell the skeleton of {features} features a frame; pass skeleton=...")
        return name

    def _repair(self, src: torch.Tensor, observed_frames: int) -> torch.Tensor:
        if self.pre is None or not torch.isnan(src).any():
            return src
        b, t, f = src.shape
        self._skeleton_for(f)
        head = src[:, :observed_frames].detach().cpu().numpy().reshape(b, observed_frames, f // 3, 3) * self.mm_per_unit
        repaired = self.pre.repair(head).positions / self.mm_per_unit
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
        out = self.model(src, *args, **kwargs)
        if self.post is not None:
            out = self._refine(src, out, input_n)
        return out

    def _refine(self, src, out, input_n):
        b, _, f = src.shape
        observed = src[:, :input_n].detach().cpu().numpy().reshape(b, input_n, f // 3, 3) * self.mm_per_unit
        if self.kind == "pgbig":
            final = out[0]
            forecast = final[:, input_n:].detach().cpu().numpy().reshape(b, -1, f // 3, 3) * self.mm_per_unit
            refined = self.post.refine_batch(observed, forecast) / self.mm_per_unit
            final = final.clone()
            final[:, input_n:] = torch.from_numpy(np.asarray(refined, np.float32).reshape(b, -1, f)).to(final)
            return (final, *out[1:])
        kernel = getattr(self.model, "kernel_size", 10)
        rows = out[:, kernel:]  # (B, output_n, itera, F)
        chronological = rows.transpose(1, 2).reshape(b, -1, f).detach().cpu().numpy().reshape(b, -1, f // 3, 3) * self.mm_per_unit
        refined = np.asarray(self.post.refine_batch(observed, chronological) / self.mm_per_unit, np.float32)
        refined = torch.from_numpy(refined.reshape(b, rows.shape[2], rows.shape[1], f)).transpose(1, 2).to(out)
        out = out.clone()
        out[:, kernel:] = refined
        return out


def dropin(model: torch.nn.Module, kind: str, *, pre: RepairStage | None = None, post: RefineStage | None = None,
           skeleton: str | None = None, mm_per_unit: float = 1.0) -> DropIn:
    """Wrap ``model`` so an existing evaluation script can call it unchanged on inputs with NaN."""
    return DropIn(model, kind, pre=pre, post=post, skeleton=skeleton, mm_per_unit=mm_per_unit)
