"""The pelvis frame: rotate poses seen from any camera into the frame a model was trained in, and back.

Human3.6M's reader zeroes every frame's root rotation (the protocols do), so a model trained on it only ever saw
poses in the pelvis's own frame: hips on the x axis, the spine up. A 3D pose estimator reports the same body in
its camera's frame. Each frame's rotation is found from the vectors root -> right hip, root -> left hip and
root -> spine against the model's mean pose (a least-squares rotation, Kabsch), frames that see too little of them
take the rotation interpolated between their neighbours (scipy's Slerp), and a noisy sequence has its rotations
smoothed in time, so the estimator's jitter on three joints does not turn the whole body. A sequence already in the
pelvis frame (its hips where the mean pose has them) keeps the identity.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation, Slerp

from posefix import skeletons

# The joints that fix the pelvis frame: the root and three of its children.
FRAME_JOINTS = ("Hips", "RightUpLeg", "LeftUpLeg", "Spine1")
# Weights of the three vectors: the hips fix the frame best (the spine bends).
FRAME_WEIGHTS = np.array([1.0, 1.0, 0.5])
SMOOTHING_FRAMES = 7
# A sequence whose hips lie this close (mm, averaged over its frames) to the mean pose's is already in the pelvis
# frame and is left as it is: the spine, which the rotation also reads, bends, so a found frame is a degree or two
# off the exact one the model was trained in.
CANONICAL_TOLERANCE_MM = 15.0


def frame_joints(skeleton: str) -> list[int] | None:
    """Indices of ``FRAME_JOINTS`` on ``skeleton``, or None where it lacks one (then no pelvis frame can be found)."""
    names = skeletons.get(skeleton).joint_names
    if not all(name in names for name in FRAME_JOINTS):
        return None
    return [names.index(name) for name in FRAME_JOINTS]


def _kabsch(reference: np.ndarray, seen: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(N, K, 3) vectors seen, (K, 3) their reference, (N, K) weights -> (N, 3, 3) rotations R with seen ~ R reference."""
    return _nearest_rotation(np.einsum("nk,nki,kj->nij", weights, seen, reference))


def pelvis_rotations(positions: np.ndarray, mask: np.ndarray, mean_pose: np.ndarray, joints: list[int],
                     smooth: np.ndarray | None = None) -> np.ndarray | None:
    """(B, T, J, 3) positions, (B, T, J) mask -> (B, T, 3, 3) each frame's rotation from the pelvis frame
    (positions ~ R @ pelvis-frame positions), or None where no frame of a sequence fixes it. ``smooth`` (B,)
    marks noisy sequences, whose rotations are smoothed over ``SMOOTHING_FRAMES`` frames."""
    root, children = joints[0], joints[1:]
    batch, frames = positions.shape[:2]
    vectors = np.nan_to_num(positions[:, :, children] - positions[:, :, root:root + 1]).astype(np.float64)
    seen = mask[:, :, children] & mask[:, :, root:root + 1]
    reference = mean_pose[children] - mean_pose[root]
    # Two independent directions are needed: the spine and at least one hip.
    fixed = seen[..., 2] & seen[..., :2].any(axis=-1)
    if not fixed.any(axis=1).all():
        return None
    weights = seen * FRAME_WEIGHTS
    rotations = _kabsch(reference, vectors.reshape(-1, 3, 3), weights.reshape(-1, 3)).reshape(batch, frames, 3, 3)
    hips_seen = seen[..., :2, None]
    mean_hips = (vectors[:, :, :2] * hips_seen).sum(axis=1) / np.maximum(hips_seen.sum(axis=1), 1)  # (B, 2, 3)
    off = np.linalg.norm(mean_hips - reference[:2], axis=-1)
    canonical = (np.where(hips_seen.any(axis=1)[..., 0], off, 0.0) < CANONICAL_TOLERANCE_MM).all(axis=1)
    for b in range(batch):
        if canonical[b]:
            rotations[b] = np.eye(3)
            continue
        known = np.flatnonzero(fixed[b])
        if len(known) < frames:
            times = np.clip(np.arange(frames), known[0], known[-1])
            if len(known) == 1:
                rotations[b] = rotations[b, known[0]]
            else:
                rotations[b] = Slerp(known, Rotation.from_matrix(rotations[b, known]))(times).as_matrix()
        if smooth is not None and smooth[b] and frames >= 3:
            window = min(SMOOTHING_FRAMES, frames if frames % 2 else frames - 1)
            averaged = savgol_filter(rotations[b], window, min(2, window - 1), axis=0, mode="interp")
            rotations[b] = _nearest_rotation(averaged)
    return rotations.astype(np.float32)


def _nearest_rotation(matrices: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> the nearest rotation to each (the orthogonal factor of its SVD, a reflection turned proper)."""
    u, _, vt = np.linalg.svd(matrices)
    sign = np.sign(np.linalg.det(u @ vt))
    u[..., -1] *= sign[:, None]
    return u @ vt


def to_pelvis_frame(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(..., B, T, J, 3) positions -> the same in each frame's pelvis frame (R^T p)."""
    return np.einsum("btji,...btkj->...btki", rotations, positions)


def from_pelvis_frame(positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """The inverse of ``to_pelvis_frame`` (R p)."""
    return np.einsum("btij,...btkj->...btki", rotations, positions)
