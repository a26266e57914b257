"""The CMU-Mocap train/test split as canonical sequences and fixed-length windows."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from posefix.errors import PosefixInputError
from posefix.io.expmap import read_expmap
from posefix.sequence import Sequence

DEFAULT_DATA = Path("..") / "shared" / "data" / "cmu_mocap"


def find_data_root(data: str | os.PathLike | None = None) -> Path:
    """The CMU-Mocap folder: ``data``, $POSEFIX_DATA, or ../shared/data/cmu_mocap."""
    candidates = [Path(data)] if data else []
    if os.environ.get("POSEFIX_DATA"):
        candidates.append(Path(os.environ["POSEFIX_DATA"]))
    candidates += [DEFAULT_DATA, Path(__file__).resolve().parents[3] / "shared" / "data" / "cmu_mocap"]
    for root in candidates:
        if (root / "train").is_dir() or (root / "test").is_dir():
            return root
        if (root / "cmu_mocap" / "test").is_dir():
            return root / "cmu_mocap"
    raise PosefixInputError(
        f"no CMU-Mocap data found (looked in {', '.join(str(c) for c in candidates)}); "
        "pass --data DIR pointing at a folder with train/ and test/"
    )


def split_files(root: Path, split: str) -> list[Path]:
    files = sorted((root / split).glob("*/*.txt"))
    if not files:
        raise PosefixInputError(f"{root / split}: no <action>/<action>_<k>.txt files")
    return files


def load_split(
    root: str | os.PathLike, split: str, *, fps: float = 25.0, skeleton: str = "cmu25", phase: float = 0.0
) -> list[tuple[str, Sequence]]:
    """Every file of ``split`` ("train" or "test") as (action/name, Sequence)."""
    root = Path(root)
    return [
        (file_name(f), read_expmap(f, fps=fps, skeleton=skeleton, format="cmu", phase=phase))
        for f in split_files(root, split)
    ]


def file_name(path: Path) -> str:
    """How the splits name a file: its action folder and stem, e.g. ``walking/walking_5``."""
    return f"{path.parent.name}/{path.stem}"


def windows(sequences: list[Sequence], length: int, stride: int) -> np.ndarray:
    """All windows of ``length`` frames at ``stride`` over each sequence, stacked: (N, length, J, 3)."""
    out = [
        seq.positions[start:start + length]
        for seq in sequences
        for start in range(0, seq.num_frames - length + 1, stride)
    ]
    if not out:
        raise PosefixInputError(f"no sequence is long enough for a window of {length} frames")
    return np.stack(out).astype(np.float32)


# --- Human3.6M (exp-map release, 50 Hz; users bring their own copy) ---

H36M_ACTIONS = ("walking", "eating", "smoking", "discussion", "directions", "greeting", "phoning", "posing",
                "purchases", "sitting", "sittingdown", "takingphoto", "waiting", "walkingdog", "walkingtogether")
H36M_SPLITS = {"train": ("S1", "S6", "S7", "S8", "S9"), "validation": ("S11",), "test": ("S5",)}
DEFAULT_H36M = Path("data") / "h36m"


def find_h36m_root(data: str | os.PathLike | None = None, subjects=("S5",)) -> Path:
    """The Human3.6M folder holding ``S<k>/<action>_<1|2>.txt``: ``data``, $POSEFIX_H36M, or ./data/h36m."""
    candidates = [Path(data)] if data else []
    if os.environ.get("POSEFIX_H36M"):
        candidates.append(Path(os.environ["POSEFIX_H36M"]))
    candidates.append(DEFAULT_H36M)
    for root in candidates:
        if all((root / s).is_dir() for s in subjects):
            return root
    raise PosefixInputError(
        f"no Human3.6M exp-map files for {', '.join(subjects)} (looked in {', '.join(str(c) for c in candidates)}); "
        "pass --data DIR with S5/walking_1.txt ..., or unpack the packed copy: ../shared/data/h36m/unpack.sh data/h36m"
    )


def h36m_actions_with_both(root: Path, subject: str) -> list[str]:
    """The actions of ``subject`` whose two sub-actions are both present (the protocols need both)."""
    return [a for a in H36M_ACTIONS if all((root / subject / f"{a}_{k}.txt").is_file() for k in (1, 2))]
