"""Forward kinematics of exp-map rows, as the forecasting protocol does it.

Row-vector convention: ``R_glob[i] = R_loc[i] @ R_glob[parent]`` and
``p[i] = offset[i] @ R_glob[parent] + p[parent]``. Joints whose parent is the
root keep their offset and local rotation, so root translation and root
rotation are dropped: poses are root-relative in the body frame, y up.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from posefix.skeletons import Skeleton


def protocol_fk(expmaps: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """(T, J, 3) exp-maps of a full skeleton -> (T, J, 3) joint positions in mm."""
    frames, joints, _ = expmaps.shape
    local = Rotation.from_rotvec(expmaps.reshape(-1, 3)).as_matrix().reshape(frames, joints, 3, 3)
    offsets = skeleton.offsets_mm
    positions = np.zeros((frames, joints, 3))
    rotations = np.empty_like(local)
    rotations[:, 0] = local[:, 0]
    for j in range(1, joints):
        parent = skeleton.parents[j]
        if parent > 0:
            rotations[:, j] = local[:, j] @ rotations[:, parent]
            positions[:, j] = offsets[j] @ rotations[:, parent] + positions[:, parent]
        else:
            rotations[:, j] = local[:, j]
            positions[:, j] = offsets[j]
    return positions
