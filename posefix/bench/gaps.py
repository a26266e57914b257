"""Gaps longer than a Repairer's window, in whole recordings (`posefix bench --task gaps`).

The protocols' corruptions fit inside one model window (25 or 50 frames), where the Repairer's steps for longer gaps
(``GAP_STEPS``) cannot act. Here the protocol's test recordings, at its rate and on its skeleton, are cut into 12 s
pieces (evenly spread over the split), and each piece gets one gap centred in its middle third (seeded): every
joint missing for N frames (``all-missing-N``) or the right leg missing for N frames (``leg-missing-N``). Score:
r-ADE (mm) over the hidden joints of the mean of the samples, linear interpolation beside.
"""

from __future__ import annotations

import time

import numpy as np

from posefix import skeletons
from posefix.bench.records import Record
from posefix.errors import PosefixInputError
from posefix.io.dataset import find_root, load_split
from posefix.pipeline import Pipeline
from posefix.stages import RepairStage

GAP_STEPS = ("sparse-window-fallback", "unseen-joint-interpolation")
PIECE_SECONDS = 12.0
GAP_KINDS = ("all", "leg")
PROTOCOL_SKELETONS = {"cmu25@25fps": "cmu25", "h36m22@25fps": "h36m22", "h36m17@25fps": "h36m17"}


def gap_pieces(protocol: str, data=None, *, count: int = 60, fps: float = 25.0) -> np.ndarray:
    """(count, frames, J, 3) mm: 12 s pieces of the protocol's test recordings, evenly spread over them."""
    if protocol not in PROTOCOL_SKELETONS:
        raise PosefixInputError(f"--task gaps cuts whole recordings of {', '.join(PROTOCOL_SKELETONS)}; not {protocol!r}")
    skeleton = PROTOCOL_SKELETONS[protocol]
    sequences = [seq for _, seq in load_split(find_root(data, skeleton, "test"), "test", fps=fps, skeleton=skeleton)]
    return cut_pieces(sequences, fps, count, f"test recording of {protocol}")


def cut_pieces(sequences, fps: float, count: int, what: str = "recording") -> np.ndarray:
    """(count, frames, J, 3) mm: 12 s pieces of ``sequences`` (each cut end to end), evenly spread over them."""
    frames = round(PIECE_SECONDS * fps)
    pieces = [seq.positions[start:start + frames] for seq in sequences
              for start in range(0, len(seq.positions) - frames + 1, frames)]
    if not pieces:
        raise PosefixInputError(f"no {what} is {PIECE_SECONDS:g} s long")
    chosen = np.unique(np.linspace(0, len(pieces) - 1, min(count, len(pieces))).round().astype(int))
    return np.stack([pieces[i] for i in chosen]).astype(np.float32)


def gap_masks(shape: tuple[int, int, int], kind: str, length: int, skeleton: str, rng: np.random.Generator) -> np.ndarray:
    """(N, T, J) True where observed: one gap of ``length`` frames per piece, its centre in the piece's middle third
    (so a gap of up to two thirds of the piece has observed frames on both sides)."""
    pieces, frames, joints = shape
    if not 0 < length <= 2 * frames // 3:
        raise PosefixInputError(f"a gap of {length} frames does not fit a {frames}-frame piece with its centre in the "
                                f"middle third; choose 1 to {2 * frames // 3}")
    hidden = list(range(joints)) if kind == "all" else skeletons.get(skeleton).limb("right_leg")
    mask = np.ones(shape, dtype=bool)
    for i, centre in enumerate(rng.integers(frames // 3, 2 * frames // 3 + 1, size=pieces)):
        start = centre - length // 2
        mask[i, start:start + length, hidden] = False
    return mask


def run_gap_bench(pieces: np.ndarray, methods: dict[str, RepairStage], *, skeleton: str, protocol: str = "",
                  gaps=(30, 60, 100, 150), fps: float = 25.0, seed: int = 0, samples: int = 5,
                  on_progress=None) -> list[Record]:
    """r-ADE records of every method on every gap pattern (``all-missing-N``, ``leg-missing-N``); ``on_progress`` is
    called with each record."""
    rng = np.random.default_rng(seed)
    masks = {f"{kind}-missing-{n}": gap_masks(pieces.shape[:3], kind, n, skeleton, rng) for n in gaps for kind in GAP_KINDS}
    observed = {pattern: np.where(mask[..., None], pieces, np.nan).astype(np.float32) for pattern, mask in masks.items()}
    records = []
    for name, method in methods.items():
        options = {"samples": samples} if "samples" in method.options else {}
        for pattern, mask in masks.items():
            start = time.perf_counter()
            result = Pipeline(pre=method)(observed[pattern], mask, fps=fps, seed=seed, repair_options=options)
            seconds = time.perf_counter() - start
            error = np.linalg.norm(result.repaired - pieces, axis=-1)[~mask].mean()
            records.append(Record(name, pattern, "r-ADE", float(error), n_windows=len(pieces), seconds=seconds,
                                  task="gaps", protocol=protocol))
            if on_progress:
                on_progress(records[-1])
    return records
