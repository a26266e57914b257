"""The fixed benchmark protocols of PROTOCOLS.md, as window sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posefix.errors import PosefixInputError
from posefix.io.dataset import find_data_root, load_split, windows

PROTOCOLS = ("cmu25@25fps",)


@dataclass
class WindowSet:
    protocol: str
    observed: int  # observed frames per window
    future: int  # future frames per window
    fps: float
    skeleton: str
    windows: np.ndarray  # (N, observed + future, J, 3) mm

    @property
    def past(self) -> np.ndarray:
        return self.windows[:, : self.observed]

    @property
    def target(self) -> np.ndarray:
        return self.windows[:, self.observed:]


def p1_windows(data=None, *, task: str, quick: bool = False, fps: float = 25.0) -> WindowSet:
    """Protocol P1: cmu25 at 25 fps, test split, stride 10; 50-frame windows for repair, 50 + 25 for forecasting.

    With another ``fps`` (repair only) the same 2 s windows are read from the recordings at that rate:
    50 * fps / 25 frames, every 10 * fps / 25 frames, so a rate regression shows beside the protocol's rows.
    """
    if fps != 25.0 and task != "repair":
        raise PosefixInputError("P1 forecasting windows are at 25 fps only; other rates are for --task repair")
    root = find_data_root(data)
    sequences = [seq for _, seq in load_split(root, "test", fps=fps, skeleton="cmu25")]
    future = 0 if task == "repair" else 25
    observed, stride = round(50 * fps / 25.0), max(1, round(10 * fps / 25.0))
    stack = windows(sequences, observed + future, stride)
    if quick:
        stack = stack[::5]
    protocol = "cmu25@25fps" if fps == 25.0 else f"cmu25@25fps windows at {fps:g} fps"
    return WindowSet(protocol, observed, future, fps, "cmu25", stack)


def protocol_windows(protocol: str, data=None, *, task: str, quick: bool = False) -> WindowSet:
    if protocol != "cmu25@25fps":
        raise PosefixInputError(f"unknown protocol {protocol!r}; available: {', '.join(PROTOCOLS)}")
    return p1_windows(data, task=task, quick=quick)
