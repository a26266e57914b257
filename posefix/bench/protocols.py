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


def p1_windows(data=None, *, task: str, quick: bool = False) -> WindowSet:
    """Protocol P1: cmu25 at 25 fps, test split, stride 10; 50-frame windows for repair, 50 + 25 for forecasting."""
    root = find_data_root(data)
    sequences = [seq for _, seq in load_split(root, "test", fps=25.0, skeleton="cmu25")]
    future = 0 if task == "repair" else 25
    stack = windows(sequences, 50 + future, 10)
    if quick:
        stack = stack[::5]
    return WindowSet("cmu25@25fps", 50, future, 25.0, "cmu25", stack)


def protocol_windows(protocol: str, data=None, *, task: str, quick: bool = False) -> WindowSet:
    if protocol != "cmu25@25fps":
        raise PosefixInputError(f"unknown protocol {protocol!r}; available: {', '.join(PROTOCOLS)}")
    return p1_windows(data, task=task, quick=quick)
