"""3D pose estimator output in: keypoint arrays (npy, npz, JSON) to posefix's canonical positions.

Estimators (VideoPose3D, MotionBERT, mmpose, MediaPipe) write (frames, joints, 3) arrays in their own units
and axes, often with a per-joint confidence. ``read_keypoints`` reads the file as it is; ``to_canonical``
maps the joints onto ``h36m17``, converts to millimetres, turns the axes so that y is up, makes the pose
root-relative (the root trajectory is kept beside it) and says in ``notes`` what it assumed. A joint that is
not finite, or whose confidence is 0, is missing.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posefix import skeletons
from posefix.baselines import interpolate_missing
from posefix.errors import PosefixInputError

# MediaPipe BlazePose's 33 world landmarks, by index, and how each h36m17 joint is made from them. BlazePose has
# no spine, thorax or head-top landmark: they are made from the hips, shoulders and ears as named here.
MEDIAPIPE_TO_H36M17 = {
    0: ("pelvis", "mid-hips (23, 24)", (23, 24)),
    1: ("right hip", "24", (24,)), 2: ("right knee", "26", (26,)), 3: ("right ankle", "28", (28,)),
    4: ("left hip", "23", (23,)), 5: ("left knee", "25", (25,)), 6: ("left ankle", "27", (27,)),
    7: ("spine", "midway between mid-hips and mid-shoulders", (23, 24, 11, 12)),
    8: ("thorax", "mid-shoulders (11, 12)", (11, 12)),
    9: ("neck/nose", "nose (0)", (0,)),
    10: ("head", "mid-ears (7, 8)", (7, 8)),
    11: ("left shoulder", "11", (11,)), 12: ("left elbow", "13", (13,)), 13: ("left wrist", "15", (15,)),
    14: ("right shoulder", "12", (12,)), 15: ("right elbow", "14", (14,)), 16: ("right wrist", "16", (16,)),
}
LAYOUTS = {"h36m17": 17, "mediapipe33": 33}
UNITS_MM = {"m": 1000.0, "cm": 10.0, "mm": 1.0}
# Axis turns that bring each convention's up direction onto +y (proper rotations: handedness is kept).
UP_AXES = {"y": np.eye(3), "-y": np.diag([1.0, -1.0, -1.0]), "z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])}
# h36m17 joints: pelvis, the hips, knees and ankles, and the head.
PELVIS, R_HIP, R_KNEE, R_ANKLE, L_HIP, L_KNEE, L_ANKLE, HEAD = 0, 1, 2, 3, 4, 5, 6, 10
LEG_BONES = ((R_HIP, R_KNEE), (R_KNEE, R_ANKLE), (L_HIP, L_KNEE), (L_KNEE, L_ANKLE))
ARRAY_KEYS = ("positions", "keypoints_3d", "keypoints", "poses_3d", "pose_3d", "reconstruction", "joints_3d")
CONFIDENCE_KEYS = ("confidence", "scores", "keypoint_scores", "visibility")


@dataclass
class Keypoints:
    positions: np.ndarray  # (T, J, 3) as in the file
    confidence: np.ndarray | None  # (T, J) in [0, 1]
    fps: float | None


@dataclass
class Canonical:
    positions: np.ndarray  # (T, 17, 3) mm, root-relative, y up, NaN where missing
    mask: np.ndarray  # (T, 17)
    confidence: np.ndarray | None
    root_mm: np.ndarray  # (T, 3) the pelvis trajectory removed, in the same axes
    notes: list[str] = field(default_factory=list)
    swapped_sides: float = 0.0  # fraction of bent-knee frames whose knees bend backwards (0.5 and more: swapped)


def read_keypoints(path: str | Path) -> Keypoints:
    """(frames, joints, 3) or (frames, joints, 4: x, y, z, confidence) from .npy, .npz or .json."""
    path = Path(path)
    if not path.is_file():
        raise PosefixInputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    fps, confidence = None, None
    if suffix == ".npz" and not zipfile.is_zipfile(path):
        raise PosefixInputError(f"{path}: not an .npz archive (keypoints are read from .npy, .npz or .json files)")
    try:
        if suffix == ".npy":
            array = np.load(path, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                key = next((k for k in ARRAY_KEYS if k in data), None) or (data.files[0] if len(data.files) == 1 else None)
                if key is None:
                    raise PosefixInputError(f"{path}: no keypoint array; name it one of {', '.join(ARRAY_KEYS)} "
                                            f"(the file has {', '.join(data.files)})")
                array = data[key]
                found = next((k for k in CONFIDENCE_KEYS if k in data), None)
                confidence = data[found] if found else None
                fps = float(data["fps"]) if "fps" in data and np.size(data["fps"]) == 1 else None
        elif suffix == ".json":
            array, confidence, fps = _from_json(json.loads(path.read_text()), path)
        else:
            raise PosefixInputError(f"{path}: keypoints are read from .npy, .npz or .json, not {suffix or 'no suffix'}")
    except (ValueError, OSError, EOFError) as exc:
        if isinstance(exc, PosefixInputError):
            raise
        raise PosefixInputError(f"{path}: not a readable {suffix} keypoint file ({exc})") from None
    array = np.asarray(array)
    if array.dtype.kind not in "fiu":
        raise PosefixInputError(f"{path}: keypoints must be numbers, got {array.dtype}")
    if array.ndim == 4 and array.shape[0] == 1:
        array = array[0]  # one person
    if array.ndim != 3 or array.shape[-1] not in (3, 4):
        raise PosefixInputError(f"{path}: keypoints must have shape (frames, joints, 3) or (frames, joints, 4), got "
                                f"{tuple(array.shape)}")
    array = array.astype(np.float64)
    if array.shape[-1] == 4:
        confidence, array = array[..., 3], array[..., :3]
    if confidence is not None:
        confidence = np.asarray(confidence, np.float64)
        if confidence.shape != array.shape[:2]:
            raise PosefixInputError(f"{path}: confidence has shape {confidence.shape}, the keypoints {array.shape[:2]}")
        if not np.all(np.isfinite(confidence)) or confidence.min() < 0 or confidence.max() > 1:
            raise PosefixInputError(f"{path}: confidences must be finite and in [0, 1]")
    return Keypoints(array, confidence, fps)


def _from_json(data, path: Path):
    fps = None
    if isinstance(data, dict):
        fps = data.get("fps")
        data = next((data[k] for k in ("frames",) + ARRAY_KEYS if k in data), None)
        if data is None:
            raise PosefixInputError(f"{path}: a JSON object needs 'frames' or one of {', '.join(ARRAY_KEYS)}")
    if isinstance(data, list) and data and isinstance(data[0], dict):
        key = next((k for k in ARRAY_KEYS if k in data[0]), None)
        if key is None:
            raise PosefixInputError(f"{path}: each frame object needs one of {', '.join(ARRAY_KEYS)}")
        frames = [frame[key] for frame in data]
        found = next((k for k in CONFIDENCE_KEYS if k in data[0]), None)
        confidence = [frame[found] for frame in data] if found else None
    else:
        frames, confidence = data, None
    try:
        array = np.asarray(frames, dtype=np.float64)
        confidence = None if confidence is None else np.asarray(confidence, dtype=np.float64)
    except (TypeError, ValueError):
        raise PosefixInputError(f"{path}: every frame must list the same number of [x, y, z] joints") from None
    return array, confidence, None if fps is None else float(fps)


def layout_of(joints: int, layout: str | None) -> str:
    if layout is None:
        found = [name for name, count in LAYOUTS.items() if count == joints]
        if not found:
            raise PosefixInputError(f"{joints} joints a frame is no layout posefix reads ({', '.join(f'{n}: {c}' for n, c in LAYOUTS.items())}); "
                                    "map them onto h36m17 first")
        return found[0]
    if layout not in LAYOUTS:
        raise PosefixInputError(f"--from {layout!r}: choose {', '.join(LAYOUTS)}")
    if LAYOUTS[layout] != joints:
        raise PosefixInputError(f"--from {layout} has {LAYOUTS[layout]} joints, the file {joints}")
    return layout


def onto_h36m17(positions: np.ndarray, confidence: np.ndarray | None, layout: str):
    """(T, J, 3) in ``layout`` -> (T, 17, 3) and (T, 17) confidences (a made joint: the least of its sources)."""
    if layout == "h36m17":
        return positions, confidence
    out = np.empty(positions.shape[:1] + (17, 3))
    conf = None if confidence is None else np.empty(positions.shape[:1] + (17,))
    for joint, (_, _, sources) in MEDIAPIPE_TO_H36M17.items():
        out[:, joint] = positions[:, list(sources)].mean(axis=1)
        if conf is not None:
            conf[:, joint] = confidence[:, list(sources)].min(axis=1)
    return out, conf


def leg_length(positions: np.ndarray) -> float:
    """Median over frames of the four leg bones' summed length, in the positions' units (NaN if never seen)."""
    lengths = sum(np.linalg.norm(positions[:, a] - positions[:, b], axis=-1) for a, b in LEG_BONES)
    finite = lengths[np.isfinite(lengths)]
    return float(np.median(finite)) if finite.size else float("nan")


def reference_leg_length_mm() -> float:
    subset = skeletons.get("h36m17")
    offsets = np.asarray(skeletons.get(subset.full).offsets_mm)  # each leg joint's parent is the one above it there too
    return float(sum(np.linalg.norm(offsets[subset.full_indices[b]]) for _, b in LEG_BONES))


def detect_units(positions: np.ndarray) -> tuple[str | None, str]:
    """The unit whose leg length is human (1.2-2.6 m of four leg bones), or None (normalised units)."""
    legs = leg_length(positions)
    for unit, mm in UNITS_MM.items():
        if 1200 <= legs * mm <= 2600:
            return unit, f"units: {unit} assumed (the legs measure {legs:.3g} {unit}; pass --units to say otherwise)"
    return None, (f"units: the legs measure {legs:.3g}, no human length in m, cm or mm; read as normalised units and "
                  f"scaled to Human3.6M's mean legs ({reference_leg_length_mm():.0f} mm of four leg bones)")


def detect_up(positions: np.ndarray) -> tuple[str, str]:
    """The axis convention whose up direction the pelvis-to-head vector follows most."""
    direction = np.nanmean(positions[:, HEAD] - positions[:, PELVIS], axis=0)
    scores = {name: (turn @ direction)[1] for name, turn in UP_AXES.items()}
    best = max(scores, key=scores.get)
    said = {"y": "y up", "-y": "y down (camera axes)", "z": "z up (world axes)"}[best]
    return best, f"axes: {said} assumed from the pelvis-to-head direction (pass --up to say otherwise)"


def backward_knees(positions: np.ndarray, min_bend_mm: float = 15.0) -> float:
    """Fraction of the frames with a bent knee in which it bends backwards, on y-up positions: a knee bends
    forwards, so a labelling with left and right swapped (whose forward direction points backwards) scores
    near 1, a right one near 0."""
    up = np.array([0.0, 1.0, 0.0])
    forward = np.cross(positions[:, L_HIP] - positions[:, R_HIP], up)
    forward /= np.maximum(np.linalg.norm(forward, axis=-1, keepdims=True), 1e-9)
    votes = []
    for hip, knee, ankle in ((R_HIP, R_KNEE, R_ANKLE), (L_HIP, L_KNEE, L_ANKLE)):
        along = positions[:, ankle] - positions[:, hip]
        t = np.sum((positions[:, knee] - positions[:, hip]) * along, axis=-1) / np.maximum(np.sum(along**2, axis=-1), 1e-9)
        offset = positions[:, knee] - (positions[:, hip] + t[:, None] * along)  # the knee off the hip-ankle line
        bend = np.sum(offset * forward, axis=-1)
        bent = np.linalg.norm(offset, axis=-1) > min_bend_mm
        votes.append(bend[bent & np.isfinite(bend)] < 0)
    votes = np.concatenate(votes)
    return float(votes.mean()) if votes.size else 0.0


def to_canonical(keypoints: Keypoints, *, layout: str | None = None, units: str | None = None, up: str | None = None,
                 swap_sides: bool = False) -> Canonical:
    notes = []
    layout = layout_of(keypoints.positions.shape[1], layout)
    if layout != "h36m17":
        notes.append(f"joints: {layout} mapped onto h36m17 (" + "; ".join(f"{name} = {how}" for name, how, _ in
                                                                      MEDIAPIPE_TO_H36M17.values() if not how.isdigit()) + ")")
    positions, confidence = onto_h36m17(keypoints.positions, keypoints.confidence, layout)
    observed = np.isfinite(positions).all(axis=-1)
    if confidence is not None:
        observed &= confidence > 0
    positions = np.where(observed[..., None], positions, np.nan)
    if not observed.any():
        raise PosefixInputError("no joint is observed in any frame (all NaN, or every confidence 0)")
    if units is None:
        units, note = detect_units(positions)
        notes.append(note)
    elif units not in UNITS_MM and units != "normalised":
        raise PosefixInputError(f"--units {units!r}: choose m, cm, mm or normalised")
    scale = UNITS_MM.get(units) or reference_leg_length_mm() / leg_length(positions)
    if not np.isfinite(scale):
        raise PosefixInputError("the legs are never seen whole, so normalised units cannot be scaled; pass --units")
    positions = positions * scale
    if up is None:
        up, note = detect_up(positions)
        notes.append(note)
    elif up not in UP_AXES:
        raise PosefixInputError(f"--up {up!r}: choose y (y up), -y (y down, camera axes) or z (z up)")
    positions = positions @ UP_AXES[up].T
    backward = backward_knees(positions)
    if swap_sides:
        perm = skeletons.get("h36m17").mirror_permutation()
        positions, observed = positions[:, perm], observed[:, perm]
        confidence = None if confidence is None else confidence[:, perm]
        notes.append("sides: left and right labels swapped as asked (--swap-sides)")
    elif backward > 0.6:
        notes.append(f"sides: left and right look swapped (the knees bend backwards in {backward:.0%} of the frames with "
                     "a bent knee); check the joint mapping, or pass --swap-sides")
    root = positions[:, PELVIS].copy()
    root_filled = _fill_nan(root)
    positions = positions - root_filled[:, None]
    return Canonical(positions.astype(np.float32), observed, None if confidence is None else confidence.astype(np.float32),
                     root_filled.astype(np.float32), notes, backward)


def _fill_nan(track: np.ndarray) -> np.ndarray:
    """(T, 3) with NaN frames filled by linear interpolation (held at the ends); zeros if never seen."""
    seen = np.isfinite(track).all(axis=-1)
    if not seen.any():
        return np.zeros_like(track)
    return interpolate_missing(track[:, None], seen[:, None])[:, 0]
