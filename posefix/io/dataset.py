"""The data sets posefix trains and benchmarks on (a registry: CMU-Mocap and Human3.6M), their splits as canonical
sequences, and fixed-length windows.

A data set is found by the skeleton asked for (``dataset_of``): cmu38 and its subsets come from CMU-Mocap,
h36m32 and its subsets from Human3.6M. Adding a third means one more ``DataSet`` entry, not changes elsewhere.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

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


def split_files(root: Path, split: str, skeleton: str = "cmu25") -> list[Path]:
    """The files of ``split`` of the data set ``skeleton`` comes from, sorted."""
    return dataset_of(skeleton).files(Path(root), split)


def load_split(
    root: str | os.PathLike, split: str, *, fps: float = 25.0, skeleton: str = "cmu25", phase: float = 0.0
) -> list[tuple[str, Sequence]]:
    """Every file of ``split`` (CMU: "train" or "test"; Human3.6M: "train", "validation" or "test") as
    (folder/name, Sequence)."""
    dataset = dataset_of(skeleton)
    return [
        (file_name(f), read_expmap(f, fps=fps, skeleton=skeleton, format=dataset.format, phase=phase))
        for f in dataset.files(Path(root), split)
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


# --- the registry ---

def _cmu_files(root: Path, split: str) -> list[Path]:
    if split not in ("train", "test"):
        raise PosefixInputError(f"CMU-Mocap has the splits train and test, not {split!r}")
    files = sorted((root / split).glob("*/*.txt"))
    if not files:
        raise PosefixInputError(f"{root / split}: no <action>/<action>_<k>.txt files")
    return files


def _h36m_files(root: Path, split: str) -> list[Path]:
    if split not in H36M_SPLITS:
        raise PosefixInputError(f"Human3.6M has the splits {', '.join(H36M_SPLITS)}, not {split!r}")
    files = [f for subject in H36M_SPLITS[split] for f in sorted((root / subject).glob("*.txt"))]
    if not files:
        raise PosefixInputError(f"{root}: no {', '.join(f'{s}/<action>_<1|2>.txt' for s in H36M_SPLITS[split])} files")
    return files


@dataclass(frozen=True)
class DataSet:
    name: str
    title: str
    format: str  # the exp-map layout of its files (posefix.io.expmap)
    full_skeleton: str
    splits: tuple[str, ...]
    validation: str | None  # the split choices are made on, if the data set has one
    licence: str
    find: Callable[..., Path]  # (data, split) -> root folder
    files: Callable[[Path, str], list[Path]]
    # The reader zeroes each frame's root rotation: every pose is in the pelvis's own frame (posefix.body_frame).
    pelvis_frame: bool = False


DATASETS = {
    "cmu": DataSet("cmu", "CMU-Mocap", "cmu", "cmu38", ("train", "test"), None,
                   "CMU Graphics Lab Motion Capture Database: free for research, may be included in products, may not be "
                   "resold as data", lambda data=None, split="train": find_data_root(data), _cmu_files),
    "h36m": DataSet("h36m", "Human3.6M", "h36m", "h36m32", tuple(H36M_SPLITS), "validation",
                    "Human3.6M: licensed for non-commercial research only; the data are not redistributed",
                    lambda data=None, split="train": find_h36m_root(data, subjects=H36M_SPLITS[split]), _h36m_files,
                    pelvis_frame=True),
}


def dataset_of(skeleton: str) -> DataSet:
    """The data set whose skeleton ``skeleton`` is (or is a subset of)."""
    from posefix import skeletons

    full = skeletons.get(skeleton).full
    for dataset in DATASETS.values():
        if dataset.full_skeleton == full:
            return dataset
    raise PosefixInputError(f"no data set has the skeleton {skeleton!r} (data sets: "
                            f"{', '.join(f'{d.name} ({d.full_skeleton} and its subsets)' for d in DATASETS.values())})")


def find_root(data: str | os.PathLike | None = None, skeleton: str = "cmu25", split: str = "train") -> Path:
    """The folder of the data set ``skeleton`` comes from that holds ``split``."""
    return dataset_of(skeleton).find(data, split)
