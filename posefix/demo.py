"""The tour on the bundled sample: corrupt -> repair -> forecast -> refine -> picture, printing the errors."""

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


def _shipped(loader, console: Console, what: str):
    try:
        return loader("cmu25")
    except PosefixWeightsError as exc:
        console.print(f"[yellow]no shipped {what} ({exc}); leaving it out[/yellow]")
        return None


def run_demo(output: Path, *, pattern: str = "leg-arm", seed: int = 0, console: Console | None = None) -> dict:
    from posefix.models import TCD, Refiner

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
    refiner = _shipped(Refiner.from_pretrained, console, "Refiner")
    tcd = _shipped(TCD.from_pretrained, console, "TCD")

    def at_1s(forecast) -> str:
        return f"{mpjpe_at(forecast[None], future[None])[1000]:.1f}"

    columns = ["zero-velocity", "constant-velocity"] + (["zero-velocity + refiner"] if refiner else [])
    table = Table(title=f"errors on the sample (mm), input: {pattern}; forecasts: MPJPE at 1000 ms")
    table.add_column("repair")
    for column in ["r-ADE"] + columns:
        table.add_column(column, justify="right")
    results = {}

    def add_row(name: str, past: np.ndarray, r_ade_text: str) -> None:
        row = [name, r_ade_text]
        for predictor in (ZeroVelocity(), ConstantVelocity()):
            out = Pipeline(predictor=predictor, post=refiner if predictor.name == "zero-velocity" else None)(past, horizon=len(future))
            row.append(at_1s(out.forecast))
            if out.refined is not None:
                refined_text = at_1s(out.refined)
            results[(name, predictor.name)] = out
        table.add_row(*(row + ([refined_text] if refiner else [])))

    add_row("clean input (no corruption)", clean_past, "-")
    for name, stage in _repairers(console).items():
        repaired = stage.repair(corrupted.positions, corrupted.mask).positions  # once, for every predictor
        add_row(name, repaired, f"{r_ade(repaired, clean_past, ~corrupted.mask):.1f}")
    console.print(table)
    if tcd is not None:
        clean_tcd = tcd.forecast(clean_past, horizon=len(future), seed=seed).positions
        occluded_tcd = tcd.forecast(corrupted.positions, corrupted.mask, horizon=len(future), seed=seed)
        console.print(f"TCD forecast, MPJPE at 1000 ms: {at_1s(clean_tcd)} mm from the clean input, "
                      f"{at_1s(occluded_tcd.positions)} mm reading the {pattern} input itself "
                      f"(its repair: r-ADE {r_ade(occluded_tcd.repaired, clean_past, ~corrupted.mask):.1f} mm)")

    best = "repairer" if ("repairer", "zero-velocity") in results else "pca"
    out = results[(best, "zero-velocity")]
    repaired = sequence.with_positions(out.repaired, np.ones_like(corrupted.mask))
    extra = {} if out.refined is None else {"refined": out.refined}
    save(output / "repaired.npz", repaired, observed_mask=corrupted.mask, forecast=out.forecast, **extra)
    picture = plot_sequence(out.repaired, output / "demo.png", skeleton=sequence.skeleton, mask=corrupted.mask,
                            forecast=out.forecast, refined=out.refined, fps=sequence.fps,
                            title=f"{pattern}, repaired by {best}, zero-velocity forecast" + (" and refined" if refiner else ""))
    console.print(f"wrote {output / 'repaired.npz'} and {picture} (blue observed, red repaired, orange forecast"
                  f"{', green refined' if refiner else ''})")
    return results
