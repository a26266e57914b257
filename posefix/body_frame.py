"""The pelvis frame: rotate poses seen from any camera into the frame a model was trained in, and back.

Human3.6M's reader zeroes every frame's root rotation (the protocols do), so a model trained on it only ever saw
poses in the pelvis's own frame: hips on the x axis, the spine up. A 3D pose estimator reports the same body in
its camera's frame. Each frame's rotation is found from the vectors root -> right hip, root -> left hip and
root -> spine against the model's mean pose (a least-squares rotation, Kabsch), frames that see too little of them
take the rotation interpolated between their neighbours (scipy's Slerp), and a noisy sequence has each rotation
fitted to a window of frames at once, so the estimator's jitter on three joints does not turn the whole body. A
sequence already in the pelvis frame (its hips where the mean pose has them) keeps the identity.

The hips fix a frame's x axis exactly, its turn about them only through the spine, which bends: a frame found frame
by frame from the spine wobbles as the body bends, which the model never saw (the reader zeroes the root rotation
of every frame). With ``steady`` an exact sequence's frames take their x axis from their own hips and the up axis
from the mean over a window of frames, so the frame follows the body's turns and not its spine.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from posefix import skeletons

# The joints that fix the pelvis frame: the root and three of its children.
FRAME_JOINTS = ("Hips", "RightUpLeg", "LeftUpLeg", "Spine1")
# Weights of the three vectors: the hips fix the frame best (the spine bends).
FRAME_WEIGHTS = np.array([1.0, 1.0, 0.5])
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


def pelvis_rotations(positions: np.ndarray, mask: np.ndarray, mean_pose: np.ndarray, joints: list[int],
                     pool: np.ndarray | None = None, steady: np.ndarray | None = None) -> np.ndarray | None:
    """(B, T, J, 3) positions, (B, T, J) mask -> (B, T, 3, 3) each frame's rotation from the pelvis frame
    (positions ~ R @ pelvis-frame positions), or None where no frame of a sequence fixes it.

    ``pool`` (B,) frames: a sequence's rotation at each frame is fitted to that many frames around it at once (kept
    inside the sequence), not to the frame alone. Noisy sequences need it: a 50 mm error on a hip 130 mm from the
    root turns a single frame's fit by tens of degrees, and one fit to a window of frames averages that out.
    ``steady`` (B,) frames: where above 0, each frame's x axis comes from its own hips and its up axis is the mean of
    the frames' up axes over that many frames around it (for exact sequences: the hips fix x exactly, the spine
    does not fix up).
    """
    root, children = joints[0], joints[1:]
    batch, frames = positions.shape[:2]
    vectors = np.nan_to_num(positions[:, :, children] - positions[:, :, root:root + 1]).astype(np.float64)
    seen = mask[:, :, children] & mask[:, :, root:root + 1]
    reference = mean_pose[children] - mean_pose[root]
    # Two independent directions are needed: the spine and at least one hip.
    fixed = seen[..., 2] & seen[..., :2].any(axis=-1)
    if not fixed.any(axis=1).all():
        return None
    # Kabsch: the rotation nearest to the weighted sum of seen x reference outer products.
    products = np.einsum("btk,btki,kj->btij", seen * FRAME_WEIGHTS, vectors, reference)
    if pool is not None:
        for b in np.flatnonzero(np.asarray(pool) > 1):
            products[b], fixed[b] = _pooled(products[b], fixed[b], int(pool[b]))
    rotations = _nearest_rotation(products.reshape(-1, 3, 3)).reshape(batch, frames, 3, 3)
    if steady is not None:
        for b in np.flatnonzero(np.asarray(steady) > 0):
            rotations[b], fixed[b] = _steady_up(rotations[b], vectors[b], seen[b], fixed[b], int(steady[b]))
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
    return rotations.astype(np.float32)


def _steady_up(rotations: np.ndarray, vectors: np.ndarray, seen: np.ndarray, fixed: np.ndarray,
               width: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3, 3) per-frame rotations, (T, 3, 3) root -> (right hip, left hip, spine) vectors and (T, 3) which were
    seen, (T,) frames that fix the frame -> the rotations with each frame's x axis along its hips (right to left, as
    in the mean pose) and its up axis (y) the mean of the fixed frames' over ``width`` frames around it, made normal to
    x; and the frames now fixed: those that fixed it, and those that see a hip with a fixed frame within ``width``."""
    up, near = _pooled(rotations[:, :, 1] * fixed[:, None], fixed, width)
    across = seen[:, 1, None] * vectors[:, 1] - seen[:, 0, None] * vectors[:, 0]
    hip = seen[:, :2].any(axis=-1)
    x = np.where(hip[:, None], across, rotations[:, :, 0])
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-9)
    y = up - (up * x).sum(axis=-1, keepdims=True) * x
    length = np.linalg.norm(y, axis=-1, keepdims=True)
    y /= np.maximum(length, 1e-9)
    usable = near & (length[:, 0] > 1e-6)
    turned = np.where(usable[:, None, None], np.stack([x, y, np.cross(x, y)], axis=-1), rotations)
    return turned, fixed | (usable & hip)


def _pooled(products: np.ndarray, fixed: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, ...) per-frame values (Kabsch products, up axes), (T,) frames that fix the frame -> the values summed over
    ``width`` frames around each frame (the run shifted to stay inside the sequence), and whether a frame that fixes
    the frame is among them."""
    frames = len(products)
    width = min(width, frames)
    start = np.clip(np.arange(frames) - width // 2, 0, frames - width)
    summed = np.concatenate([np.zeros((1,) + products.shape[1:]), np.cumsum(products, axis=0)])
    counts = np.concatenate([[0], np.cumsum(fixed)])
    return summed[start + width] - summed[start], counts[start + width] > counts[start]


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
