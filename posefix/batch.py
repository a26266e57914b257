"""Repair many files: every input file to one output file, batched, resumable, and sharded across processes.

Files of the same skeleton, rate and length go through the repair stage together (one call, up to
``batch_files`` of them). An output that exists is complete (outputs are written atomically), so a
rerun skips it: a crash loses at most the files in flight. Under ``torchrun`` (``RANK`` / ``WORLD_SIZE``
in the environment) each process takes every WORLD_SIZE-th file, so any number of processes and
machines share the work without talking to each other.
"""

from __future__ import annotations

import glob
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from posefix.errors import PosefixError, PosefixInputError
from posefix.io import load, save
from posefix.outliers import find_outliers
from posefix.stages import RepairStage


@dataclass
class BatchReport:
    done: list[Path] = field(default_factory=list)  # outputs written by this run
    skipped: list[Path] = field(default_factory=list)  # outputs that were already there
    failed: dict[Path, str] = field(default_factory=dict)  # input -> why
    seconds: float = 0.0
    windows: int = 0  # observation windows of the model's length repaired (a measure of work)


def find_inputs(sources: list[str | os.PathLike]) -> list[tuple[Path, Path]]:
    """(file, its path relative to where it was found) for every .npz a file, folder (recursively) or glob names."""
    found: dict[Path, Path] = {}
    for source in sources:
        path = Path(source)
        if path.is_dir():
            for file in sorted(path.rglob("*.npz")):
                found.setdefault(file, file.relative_to(path))
        elif path.is_file():
            found.setdefault(path, Path(path.name))
        else:
            matches = sorted(Path(m) for m in glob.glob(str(source), recursive=True) if Path(m).is_file())
            if not matches:
                raise PosefixInputError(f"{source}: no such file or folder, and no file matches it as a pattern")
            for file in matches:
                found.setdefault(file, Path(file.name))
    if not found:
        raise PosefixInputError(f"no .npz file in {', '.join(map(str, sources))}")
    relative = list(found.values())
    if len(set(relative)) != len(relative):
        duplicates = sorted({str(r) for r in relative if relative.count(r) > 1})
        raise PosefixInputError(f"several inputs would write the same output ({', '.join(duplicates)}); pass one "
                                "folder, or files with different names")
    return list(found.items())


def output_for(relative: Path, out_dir: Path) -> Path:
    name = relative.name[:-4] if relative.name.endswith(".npz") else relative.name
    return out_dir / relative.parent / f"{name}.repaired.npz"


def shard() -> tuple[int, int]:
    """(rank, world size) from torchrun's environment; (0, 1) alone."""
    return int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))


def repair_files(inputs: list[tuple[Path, Path]], out_dir: Path, stage: RepairStage, *, options: dict | None = None,
                 fps: float | None = None, skeleton: str | None = None, seed: int | None = None, batch_files: int = 16,
                 on_file: Callable[[Path, str], None] | None = None, drop_outliers: bool = False) -> BatchReport:
    """Repair this process's share of ``inputs`` into ``out_dir``; returns what happened to each. Outlier jumps are
    flagged in every output (posefix.outliers); ``drop_outliers`` repairs them as missing."""
    rank, world = shard()
    report = BatchReport()
    started = time.perf_counter()
    # A first pass reads each file only to check it and to group it; a group's files are read again when it is
    # repaired, so memory holds one batch of files, not all of them.
    groups: dict[tuple, list] = {}
    for source, relative in inputs[rank::world]:
        target = output_for(relative, out_dir)
        if target.is_file():
            report.skipped.append(target)
            if on_file:
                on_file(source, "skipped")
            continue
        try:
            seq = load(source, fps=fps, skeleton=skeleton)
        except PosefixError as exc:
            report.failed[source] = str(exc)
            if on_file:
                on_file(source, "failed")
            continue
        groups.setdefault((seq.skeleton, seq.fps, seq.num_frames, seq.confidence is not None), []).append((source, target))
    for files in groups.values():
        for start in range(0, len(files), batch_files):
            items = [(source, target, load(source, fps=fps, skeleton=skeleton))
                     for source, target in files[start:start + batch_files]]
            _repair_group(items, stage, options or {}, seed, report, on_file, drop_outliers)
    report.seconds = time.perf_counter() - started
    return report


def _repair_group(items, stage: RepairStage, options: dict, seed, report: BatchReport, on_file, drop_outliers: bool) -> None:
    """One repair call for files of one skeleton, rate and length; if it fails, each file alone, so that one bad
    file does not take the others with it."""
    sequences = [seq for _, _, seq in items]
    first = sequences[0]
    kwargs = {k: v for k, v in {**options, "skeleton": first.skeleton}.items() if k in stage.options}
    positions, mask = np.stack([s.positions for s in sequences]), np.stack([s.mask for s in sequences])
    outliers = find_outliers(positions, mask).mask
    try:
        confidence = np.stack([s.confidence for s in sequences]) if first.confidence is not None else None
        result = stage.repair(positions, mask & ~outliers if drop_outliers else mask,
                              confidence=confidence, fps=first.fps, seed=seed, **kwargs)
    except PosefixError as exc:
        if len(items) == 1:
            report.failed[items[0][0]] = str(exc)
            if on_file:
                on_file(items[0][0], "failed")
            return
        for item in items:
            _repair_group([item], stage, options, seed, report, on_file, drop_outliers)
        return
    window = getattr(getattr(stage, "config", None), "window", None) or first.num_frames
    for i, (source, target, sequence) in enumerate(items):
        extra = {"outliers": outliers[i]} if result.uncertainty is None else {"uncertainty": result.uncertainty[i],
                                                                              "outliers": outliers[i]}
        repaired = sequence.with_positions(result.positions[i], np.ones_like(sequence.mask))
        target.parent.mkdir(parents=True, exist_ok=True)
        save(target, repaired, source=source, observed_mask=sequence.extras.get("observed_mask", sequence.mask), **extra)
        report.done.append(target)
        report.windows += max(1, -(-sequence.num_frames // window))
        if on_file:
            on_file(source, "done")
