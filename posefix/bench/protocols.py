"""The fixed benchmark protocols, as window sets: cmu25@25fps (P1), h36m22@25fps, h36m17@25fps and cmu-literature (P2)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.io.dataset import find_data_root, load_split, windows
from posefix.io.expmap import read_expmap
from posefix.metrics import HORIZON_MS, horizon_frames, literature_mpjpe_per_frame, mpjpe_at, mpjpe_per_frame

PROTOCOLS = ("cmu25@25fps", "h36m22@25fps", "h36m17@25fps", "cmu-literature")


@dataclass
class WindowSet:
    protocol: str
    observed: int  # observed frames per window
    future: int  # future frames per window
    fps: float
    skeleton: str
    windows: np.ndarray  # (N, observed + future, J, 3) mm
    groups: np.ndarray | None = None  # (N,) the action of each window, where scores are averaged per action first
    full: np.ndarray | None = None  # (N, observed + future, Jfull, 3): the whole skeleton, where the score pastes into it
    horizon_fps: float | None = None  # the rate the horizons' names assume, where the literature's differs from fps
    score_on_full: bool = False  # MPJPE over ``full`` after pasting the forecast into it (the literature's convention)

    @property
    def past(self) -> np.ndarray:
        return self.windows[:, : self.observed]

    @property
    def target(self) -> np.ndarray:
        return self.windows[:, self.observed:]


def seen_from_cameras(windows: WindowSet, seed: int = 0) -> WindowSet:
    """The same windows each seen from a random camera (a uniformly random rotation a window, seeded), as a 3D pose
    estimator reports poses; scores compare with the truth turned the same way."""
    from scipy.spatial.transform import Rotation

    turns = Rotation.random(len(windows.windows), random_state=seed).as_matrix().astype(np.float32)
    turned = np.einsum("nij,ntkj->ntki", turns, windows.windows)
    return replace(windows, windows=turned, full=None if windows.full is None else np.einsum("nij,ntkj->ntki", turns, windows.full))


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


def h36m_windows(data=None, *, protocol: str = "h36m22@25fps", quick: bool = False, fps: float = 25.0) -> WindowSet:
    """The literature's Human3.6M test windows (Setting-B ``h36m22@25fps``: 50 observed + 25 future frames on 22
    joints; Setting-C ``h36m17@25fps``: 25 + 25 on 17), as HRI's test loader draws them.

    S5 at 25 Hz (every 2nd frame of the 50 Hz files, root displacement and rotation zeroed), for each action
    with both sub-actions a fresh ``RandomState(1234567890)`` draws 128 times a start in each sub-action
    (``randint(16, n - 150)``, sub-action 1 first); a window starts at ``i + 50 - observed``. ``quick`` keeps
    every 4th window.

    With another ``fps`` (repair only) the same windows, the same seconds of motion, are read at that rate (50: every
    frame of the files), so a score at the recordings' own rate shows beside the protocol's.
    """
    from posefix.io.dataset import find_h36m_root, h36m_actions_with_both

    observed, skeleton = {"h36m22@25fps": (50, "h36m22"), "h36m17@25fps": (25, "h36m17")}[protocol]
    scale = fps / 25.0  # frames at ``fps`` per protocol frame
    root = find_h36m_root(data)
    actions = h36m_actions_with_both(root, "S5")
    if not actions:
        raise PosefixInputError(f"{root / 'S5'}: no action has both sub-actions; the protocol needs <action>_1/_2.txt")
    keep = list(skeletons.get(skeleton).full_indices)
    full, groups = [], []
    for action in actions:
        paths = [root / "S5" / f"{action}_{k}.txt" for k in (1, 2)]
        # The starts are drawn on the 25 Hz motion's lengths whatever rate the windows are read at.
        at_25 = [read_expmap(path, fps=25.0, skeleton="h36m32", format="h36m").positions for path in paths]
        lengths = [len(motion) for motion in at_25]
        pair = at_25 if fps == 25.0 else [read_expmap(path, fps=fps, skeleton="h36m32", format="h36m").positions
                                          for path in paths]
        frames = round((observed + 25) * scale)
        rng = np.random.RandomState(1234567890)
        for _ in range(128):
            for motion, length in zip(pair, lengths):
                start = round((rng.randint(16, length - 150) + 50 - observed) * scale)
                full.append(motion[start:start + frames])
                groups.append(action)
    full, groups = np.stack(full).astype(np.float32), np.array(groups)
    if quick:
        full, groups = full[::4], groups[::4]
    name = protocol if fps == 25.0 else f"{protocol} windows at {fps:g} fps"
    return WindowSet(name, round(observed * scale), round(25 * scale), fps, skeleton, np.ascontiguousarray(full[:, :, keep]),
                     groups, full, score_on_full=skeleton == "h36m22")


CMU_LITERATURE_ACTIONS = ("basketball", "jumping", "running", "soccer", "walking", "washwindow")


def cmu_literature_windows(data=None, *, quick: bool = False) -> WindowSet:
    """Protocol P2 ``cmu-literature``, only to compare with published CMU tables: the test file of each action the
    literature reports, 120 Hz down-sampled by 2, 10 observed + 25 future frames at stride 1, in the literature's
    code units (0.806 mm), each frame called 40 ms as the papers do (``horizon_fps`` 25; the frames are 60 Hz)."""
    root = find_data_root(data)
    full, groups = [], []
    for action in CMU_LITERATURE_ACTIONS:
        for path in sorted((root / "test" / action).glob("*.txt")):
            motion = read_expmap(path, fps=60.0, skeleton="cmu38", format="cmu").positions / skeletons.CMU_CODE_UNIT_MM
            for start in range(0, len(motion) - 35 + 1):
                full.append(motion[start:start + 35])
                groups.append(action)
    if not full:
        raise PosefixInputError(f"{root / 'test'}: none of {', '.join(CMU_LITERATURE_ACTIONS)} has a test file")
    full, groups = np.stack(full).astype(np.float32), np.array(groups)
    if quick:
        full, groups = full[::5], groups[::5]
    keep = list(skeletons.get("cmu25").full_indices)
    return WindowSet("cmu-literature", 10, 25, 60.0, "cmu25", np.ascontiguousarray(full[:, :, keep]), groups, full,
                     horizon_fps=25.0, score_on_full=True)


def protocol_windows(protocol: str, data=None, *, task: str, quick: bool = False, fps: float | None = None) -> WindowSet:
    """The protocol's windows; ``fps`` (repair only, not cmu-literature) reads the same windows at another rate."""
    if protocol not in PROTOCOLS:
        raise PosefixInputError(f"unknown protocol {protocol!r}; available: {', '.join(PROTOCOLS)}")
    if protocol == "cmu-literature":
        if task == "repair":
            raise PosefixInputError("cmu-literature is a forecasting protocol; repair on cmu25@25fps or h36m17@25fps")
        return cmu_literature_windows(data, quick=quick)
    if fps not in (None, 25.0) and task != "repair":
        raise PosefixInputError(f"{protocol} forecasting windows are at 25 fps only; other rates are for --task repair")
    if protocol.startswith("h36m"):
        windows = h36m_windows(data, protocol=protocol, quick=quick, fps=fps or 25.0)
        if task == "repair":  # repair tasks use the observed frames only
            return replace(windows, future=0, windows=np.ascontiguousarray(windows.past), full=windows.full[:, : windows.observed])
        return windows
    return p1_windows(data, task=task, quick=quick, fps=fps or 25.0)


def protocol_mpjpe(windows: WindowSet, forecast: np.ndarray, horizons_ms=HORIZON_MS) -> dict[int, float]:
    """The protocol's MPJPE per horizon: on cmu25@25fps over the windows; on Human3.6M and cmu-literature per
    action, then the mean of the actions, over the whole skeleton after pasting the forecast into the ground
    truth where the protocol says so (h36m22: 32 joints, cmu-literature: 38; h36m17 scores its 17)."""
    if windows.groups is None:
        return mpjpe_at(forecast, windows.target, windows.fps, horizons_ms)
    frames = horizon_frames(windows.horizon_fps or windows.fps, horizons_ms)
    per_action = []
    for action in dict.fromkeys(windows.groups):
        chosen = windows.groups == action
        truth = windows.full[chosen, windows.observed:]
        if windows.score_on_full:
            per_frame = literature_mpjpe_per_frame(forecast[chosen], truth, windows.skeleton)
        else:
            per_frame = mpjpe_per_frame(forecast[chosen], windows.target[chosen])
        per_action.append([per_frame[f - 1] for f in frames])
    return dict(zip(horizons_ms, np.mean(per_action, axis=0).tolist()))
