"""Pictures of sequences: a strip of frames (PNG) or an animation (GIF).

Observed joints are drawn in blue, joints that were missing (and repaired) in
red, forecast frames in orange and the refined forecast in green over them.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from posefix import skeletons  # noqa: E402
from posefix.errors import PosefixInputError  # noqa: E402
from posefix.io.atomic import atomic_write  # noqa: E402

COLOURS = {"observed": "tab:blue", "missing": "tab:red", "forecast": "tab:orange", "refined": "tab:green"}


def _timeline(positions, mask, forecast, refined) -> list[tuple]:
    """(role, pose, mask, refined pose or None) per drawn frame: the observation, then the future."""
    frames = [("observed", positions[t], mask[t], None) for t in range(len(positions))]
    if forecast is None and refined is not None:
        forecast, refined = refined, None
    if forecast is not None:
        if refined is not None and len(refined) != len(forecast):
            raise PosefixInputError(f"the refined forecast has {len(refined)} frames but the forecast {len(forecast)}")
        role = "forecast" if refined is None else "forecast + refined"
        frames += [(role, forecast[t], np.ones(len(forecast[t]), bool), None if refined is None else refined[t])
                   for t in range(len(forecast))]
    return frames


def _bones(ax, pose, skeleton, colour) -> tuple[np.ndarray, np.ndarray]:
    # Front view: x (subject's left) horizontal, y up; z (forward) as a small oblique shift.
    xs, ys = pose[:, 0] + 0.3 * pose[:, 2], pose[:, 1]
    for parent, child in skeleton.display_bones():
        if np.isfinite(pose[[parent, child]]).all():
            ax.plot(xs[[parent, child]], ys[[parent, child]], color=colour, lw=2)
    return xs, ys


def _draw(ax, pose, mask, role, skeleton, limits, refined=None) -> None:
    ax.cla()
    colour = COLOURS["observed" if role == "observed" else "forecast"]
    xs, ys = _bones(ax, pose, skeleton, colour)
    if refined is not None:
        _bones(ax, refined, skeleton, COLOURS["refined"])
    seen = mask & np.isfinite(pose).all(-1)
    ax.scatter(xs[seen], ys[seen], s=12, color=colour)
    repaired = ~mask & np.isfinite(pose).all(-1)
    if repaired.any():
        ax.scatter(xs[repaired], ys[repaired], s=40, facecolors="none", edgecolors=COLOURS["missing"], lw=1.5)
    ax.set_xlim(*limits[0])
    ax.set_ylim(*limits[1])
    ax.set_aspect("equal")
    ax.axis("off")


def _limits(frames) -> tuple[tuple[float, float], tuple[float, float]]:
    stack = np.concatenate([f[1] for f in frames] + [f[3] for f in frames if f[3] is not None])
    xs, ys = stack[:, 0] + 0.3 * stack[:, 2], stack[:, 1]
    pad = 100.0
    return (np.nanmin(xs) - pad, np.nanmax(xs) + pad), (np.nanmin(ys) - pad, np.nanmax(ys) + pad)


def plot_sequence(
    positions: np.ndarray,
    out: str | os.PathLike,
    *,
    skeleton: str,
    mask: np.ndarray | None = None,
    forecast: np.ndarray | None = None,
    refined: np.ndarray | None = None,
    fps: float = 25.0,
    panels: int = 8,
    title: str | None = None,
) -> Path:
    """Draw a sequence (T, J, 3) mm to ``out`` (.png: a strip of ``panels`` frames; .gif: an animation)."""
    out = Path(out)
    if out.suffix not in (".png", ".gif"):
        raise PosefixInputError(f"{out}: pictures are written as .png (frames) or .gif (animation)")
    skel = skeletons.get(skeleton)
    positions = np.asarray(positions, dtype=np.float32)
    mask = ~np.isnan(positions).any(-1) if mask is None else np.asarray(mask, bool)
    frames = _timeline(positions, mask, forecast, refined)
    limits = _limits(frames)
    if out.suffix == ".png":
        chosen = np.linspace(0, len(frames) - 1, min(panels, len(frames))).round().astype(int)
        fig, axes = plt.subplots(1, len(chosen), figsize=(2.0 * len(chosen), 3.2))
        for ax, index in zip(np.atleast_1d(axes), chosen):
            role, pose, m, refined_pose = frames[index]
            _draw(ax, pose, m, role, skel, limits, refined_pose)
            ax.set_title(f"{role}\nt = {(index - len(positions) + 1) / fps:+.2f} s", fontsize=8)
        if title:
            fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        atomic_write(out, lambda tmp: fig.savefig(tmp, format="png", dpi=90))
    else:
        fig, ax = plt.subplots(figsize=(3.2, 4.0))

        def update(index):
            role, pose, m, refined_pose = frames[index]
            _draw(ax, pose, m, role, skel, limits, refined_pose)
            ax.set_title(f"{title + ': ' if title else ''}{role}  t = {(index - len(positions) + 1) / fps:+.2f} s", fontsize=8)

        animation = FuncAnimation(fig, update, frames=len(frames))
        atomic_write(out, lambda tmp: animation.save(tmp, writer=PillowWriter(fps=min(fps, 25))))
    plt.close(fig)
    return out
