"""The tour on the bundled sample: corrupt -> repair -> forecast -> picture, printing the errors."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from posefix.adapters import ConstantVelocity, ZeroVelocity
from posefix.baselines import LinearInterpolation, PCACompletion
from posefix.corrupt import corrupt
from posefix.errors import PosefixWeightsError
from posefix.io import load, save
from posefix.metrics import mpjpe_at, r_ade
from posefix.pipeline import Pipeline
from posefix.plot import plot_sequence

SAMPLE = "cmu25_walking.npz"
OBSERVED = 50


def sample_path() -> Path:
    return Path(str(resources.files("posefix.data").joinpath(SAMPLE)))


def _repairers(console: Console) -> dict:
    stages = {"linear-interp": LinearInterpolation(), "pca": PCACompletion()}
    try:
        from posefix.models import Repairer

        stages["repairer"] = Repairer.from_pretrained("cmu25")
    except PosefixWeightsError as exc:
        console.print(f"[yellow]no shipped Repairer ({exc}); showing the baselines only[/yellow]")
    return stages


def run_demo(output: Path, *, pattern: str = "leg-arm", seed: int = 0, console: Console | None = None) -> dict:
    console = console or Console()
    output.mkdir(parents=True, exist_ok=True)
    sequence = load(sample_path())
    clean_past, future = sequence.positions[:OBSERVED], sequence.positions[OBSERVED:]
    console.print(f"sample: {sample_path().name}, {sequence.num_frames} frames at {sequence.fps:g} fps "
                  f"({OBSERVED} observed + {len(future)} to forecast), skeleton {sequence.skeleton}")
    corrupted = corrupt(clean_past, pattern, seed, sequence.skeleton)
    observed = sequence.with_positions(corrupted.positions, corrupted.mask)
    save(output / "observed.npz", observed)
    console.print(f"corrupted with {pattern}: {100 * (1 - corrupted.mask.mean()):.0f}% of joints missing -> {output / 'observed.npz'}")

    table = Table(title=f"errors on the sample (mm), input: {pattern}")
    for column in ("repair", "r-ADE", "zero-velocity @1000 ms", "constant-velocity @1000 ms"):
        table.add_column(column, justify="right" if column != "repair" else "left")
    clean_row = ["clean input (no corruption)", "-"]
    for predictor in (ZeroVelocity(), ConstantVelocity()):
        forecast = Pipeline(predictor=predictor)(clean_past, horizon=len(future)).forecast
        clean_row.append(f"{mpjpe_at(forecast[None], future[None])[1000]:.1f}")
    table.add_row(*clean_row)
    results = {}
    for name, stage in _repairers(console).items():
        repaired = stage.repair(corrupted.positions, corrupted.mask).positions  # once, for both predictors
        row = [name, f"{r_ade(repaired, clean_past, ~corrupted.mask):.1f}"]
        for predictor in (ZeroVelocity(), ConstantVelocity()):
            out = Pipeline(predictor=predictor)(repaired, horizon=len(future))
            row.append(f"{mpjpe_at(out.forecast[None], future[None])[1000]:.1f}")
            results[(name, predictor.name)] = out
        table.add_row(*row)
    console.print(table)

    best = "repairer" if ("repairer", "zero-velocity") in results else "pca"
    out = results[(best, "zero-velocity")]
    repaired = sequence.with_positions(out.repaired, np.ones_like(corrupted.mask))
    save(output / "repaired.npz", repaired, observed_mask=corrupted.mask, forecast=out.forecast)
    picture = plot_sequence(out.repaired, output / "demo.png", skeleton=sequence.skeleton, mask=corrupted.mask,
                            forecast=out.forecast, fps=sequence.fps, title=f"{pattern}, repaired by {best}, zero-velocity forecast")
    console.print(f"wrote {output / 'repaired.npz'} and {picture} (blue observed, red repaired, orange forecast)")
    return results
