"""BVH motion files in and out, parsed and written by bvhio (MIT, maintained, pure Python).

Reading: bvhio parses the hierarchy and turns each frame's channels into a local rotation and position; the
joint positions are then found for all frames at once (forward kinematics with scipy's rotations), which
bvhio's own hierarchy would do one frame at a time in Python. End sites become joints named ``<joint>_end``.

A CMU trial (the common conversion of the ASF/AMC files: 31 joints, 120 Hz) has the joints and end sites of
``cmu38`` in the same order, so it maps onto cmu38 / cmu25 and reads in the protocol's frame: root translation
and rotation dropped, as the exp-map reader does (posefix.io.fk), the root trajectory kept beside it.

Writing: positions become a rotation hierarchy. Each joint's rotation is the one that turns its bones in the
rest pose (the sequence's mean pose, bone lengths its median ones) onto the bones it has in the frame (the least
rotation for one child, the least-squares one for several: scipy's ``align_vectors``); the children of a joint
with several carry their offsets in each frame (position channels), since one rotation cannot point them all.
What is lost: the twist of every bone about its own axis (positions do not show it) and, for the other bones,
their changes of length from frame to frame (each keeps its median length).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.io.atomic import atomic_write

END_SUFFIX = "_end"
# The CMU conversion's joint names, in the order of cmu38's joints (None: an end site, named after its joint).
CMU_BVH_JOINTS = (
    "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", None,
    "RHipJoint", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", None,
    "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head", None,
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase", "LeftHandIndex1", None, "LThumb", None,
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightFingerBase", "RightHandIndex1", None, "RThumb", None,
)
# Length units a BVH may be in, as millimetres: CMU's conversion keeps the ASF unit (1/0.45 inch).
UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "inch": 25.4, "asf": 25.4 / 0.45}


@dataclass
class BvhMotion:
    """Joint positions of a BVH file, in its own units and axes."""

    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    positions: np.ndarray  # (T, J, 3) world positions
    root_rotations: Rotation  # (T,) the root joint's rotation each frame
    fps: float


def read_bvh(path: str | os.PathLike) -> BvhMotion:
    """Every joint's and end site's world position in each frame of a BVH file."""
    import bvhio

    path = Path(path)
    _check_layout(path)
    try:
        container = bvhio.readAsBvh(str(path))
    except (SyntaxError, ValueError, IndexError, UnicodeDecodeError) as exc:
        raise PosefixInputError(f"{path}: not a readable BVH file ({exc.args[0] if exc.args else exc})") from None
    frames = container.FrameCount
    if frames < 1:
        raise PosefixInputError(f"{path}: the BVH file has no frames")
    if not (container.FrameTime > 0 and math.isfinite(container.FrameTime)):
        raise PosefixInputError(f"{path}: 'Frame Time' must be a positive number of seconds, got {container.FrameTime}")
    names, parents, offsets, local_positions, local_rotations = [], [], [], [], []

    def visit(joint, parent: int) -> None:
        if len(joint.Keyframes) != frames:
            raise PosefixInputError(f"{path}: joint {joint.Name} has {len(joint.Keyframes)} frames, the file says {frames}")
        index = len(names)
        names.append(joint.Name)
        parents.append(parent)
        local_positions.append([[p.Position.x, p.Position.y, p.Position.z] for p in joint.Keyframes])
        local_rotations.append([[p.Rotation.x, p.Rotation.y, p.Rotation.z, p.Rotation.w] for p in joint.Keyframes])
        if joint.Children:
            for child in joint.Children:
                visit(child, index)
        else:
            names.append(joint.Name + END_SUFFIX)
            parents.append(index)
            site = [joint.EndSite.x, joint.EndSite.y, joint.EndSite.z]
            local_positions.append([site] * frames)
            local_rotations.append([[0.0, 0.0, 0.0, 1.0]] * frames)

    visit(container.Root, -1)
    local_positions = np.asarray(local_positions, np.float64).transpose(1, 0, 2)  # (T, J, 3)
    if not np.isfinite(local_positions).all() or not np.isfinite(local_rotations).all():
        raise PosefixInputError(f"{path}: the BVH file holds NaN or Inf values")
    quats = np.asarray(local_rotations, np.float64).transpose(1, 0, 2)
    world_rotations = [None] * len(names)
    positions = np.zeros_like(local_positions)
    for j, parent in enumerate(parents):
        local = Rotation.from_quat(quats[:, j])
        if parent < 0:
            world_rotations[j], positions[:, j] = local, local_positions[:, j]
        else:
            world_rotations[j] = world_rotations[parent] * local
            positions[:, j] = positions[:, parent] + world_rotations[parent].apply(local_positions[:, j])
    # Frame times are written rounded (1/120 as 0.008333, 120.005 Hz): a rate within 0.05% of a whole one is that one.
    fps = 1.0 / container.FrameTime
    fps = float(round(fps)) if abs(fps - round(fps)) < 5e-4 * fps else fps
    return BvhMotion(tuple(names), tuple(parents), positions, world_rotations[0], fps)


def _check_layout(path: Path) -> None:
    """Refuse what bvhio's parser would wait on forever (it reads on past the end of a file) or misread: no file,
    a hierarchy or motion section cut short."""
    if not path.is_file():
        raise PosefixInputError(f"{path}: no such file")
    try:
        lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except UnicodeDecodeError:
        raise PosefixInputError(f"{path}: not a readable BVH file (not text)") from None
    if not lines or lines[0] != "HIERARCHY":
        raise PosefixInputError(f"{path}: not a readable BVH file (it must start with HIERARCHY)")
    if "MOTION" not in lines:
        raise PosefixInputError(f"{path}: not a readable BVH file (no MOTION section: the file is cut short)")
    motion = lines.index("MOTION")
    hierarchy = " ".join(lines[1:motion])
    if hierarchy.count("{") != hierarchy.count("}"):
        raise PosefixInputError(f"{path}: not a readable BVH file (its hierarchy's braces do not pair up)")
    header = lines[motion + 1:motion + 3]
    if len(header) < 2 or not header[0].startswith("Frames:") or not header[1].startswith("Frame Time:"):
        raise PosefixInputError(f"{path}: not a readable BVH file (MOTION must be followed by 'Frames:' and 'Frame Time:')")
    try:
        frames = int(header[0].split(":", 1)[1])
    except ValueError:
        raise PosefixInputError(f"{path}: not a readable BVH file ({header[0]!r} is not a frame count)") from None
    if len(lines) - motion - 3 < frames:
        raise PosefixInputError(f"{path}: not a readable BVH file (it says {frames} frames but holds "
                                f"{len(lines) - motion - 3}: the file is cut short)")


def is_cmu(motion: BvhMotion) -> bool:
    """The CMU conversion's 31 joints and 7 end sites, in cmu38's order."""
    expected = [name or f"{previous}{END_SUFFIX}" for previous, name in zip((None,) + CMU_BVH_JOINTS, CMU_BVH_JOINTS)]
    return list(motion.joint_names) == expected


def detect_units(motion: BvhMotion, reference_mm: float) -> tuple[str, str]:
    """The unit that makes the skeleton's mean bone length closest to ``reference_mm`` (a known skeleton's)."""
    bones = [np.linalg.norm(motion.positions[0, j] - motion.positions[0, p]) for j, p in enumerate(motion.parents) if p >= 0]
    mean = float(np.mean([b for b in bones if b > 0])) if any(b > 0 for b in bones) else float("nan")
    if not math.isfinite(mean):
        raise PosefixInputError("every bone of the BVH skeleton has length 0; its units cannot be told")
    unit = min(UNITS_MM, key=lambda u: abs(math.log(mean * UNITS_MM[u] / reference_mm)))
    return unit, f"units: {unit} assumed (mean bone {mean:.3g} in the file's units; pass --units to say otherwise)"


def cmu_positions(motion: BvhMotion, mm_per_unit: float) -> tuple[np.ndarray, np.ndarray]:
    """A CMU BVH's cmu38 positions in the protocol's frame (mm, root translation and rotation dropped, y up) and
    the root trajectory (T, 3) mm that was removed (the rotation is ``motion.root_rotations``)."""
    if not is_cmu(motion):
        raise PosefixInputError("the BVH file does not have the CMU conversion's joints (Hips, LHipJoint, LeftUpLeg, ...)")
    root = motion.positions[:, 0]
    turned_back = motion.root_rotations.inv()
    relative = motion.positions - root[:, None]
    canonical = _turn(turned_back, relative)
    return (canonical * mm_per_unit).astype(np.float32), (root * mm_per_unit).astype(np.float32)


def write_bvh(path: str | os.PathLike, positions: np.ndarray, skeleton: str, fps: float, *,
              root_mm: np.ndarray | None = None, root_rotation: Rotation | None = None) -> Path:
    """Complete root-relative positions (T, J, 3) mm on ``skeleton`` -> a BVH file (mm, y up) written atomically;
    ``root_rotation`` (T,) and ``root_mm`` (T, 3), where a conversion removed them, put the body back in the world.

    A skeleton with several roots (cmu25 has no pelvis joint) hangs them from a ``root`` joint at the origin of
    the root-relative positions, the pelvis."""
    import bvhio

    skel = skeletons.get(skeleton)
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 3 or positions.shape[1:] != (skel.num_joints, 3):
        raise PosefixInputError(f"BVH export takes (frames, {skel.num_joints}, 3) positions on {skeleton}, got {positions.shape}")
    if not np.isfinite(positions).all():
        raise PosefixInputError("BVH export needs every joint in every frame: repair the sequence first (posefix repair)")
    names, parents = list(skel.joint_names), list(skel.parents)
    if parents.count(-1) > 1:
        names, parents = ["root"] + names, [-1] + [p + 1 for p in parents]
        positions = np.concatenate([np.zeros_like(positions[:, :1]), positions], axis=1)
    if root_rotation is not None:
        positions = _turn(root_rotation, positions)
    if root_mm is not None:
        positions = positions + np.asarray(root_mm, np.float64)[:, None]
    children = [[c for c, p in enumerate(parents) if p == j] for j in range(len(names))]
    bones = {c: positions[:, c] - positions[:, p] for c, p in enumerate(parents) if p >= 0}
    lengths = {c: float(np.median(np.linalg.norm(v, axis=-1))) for c, v in bones.items()}
    rest = {c: _direction(bones[c].mean(axis=0)) * lengths[c] for c in bones}
    world = [None] * len(names)
    for j in range(len(names)):
        if not children[j]:
            world[j] = world[parents[j]] if parents[j] >= 0 else Rotation.identity(len(positions))
            continue
        seen = np.stack([bones[c] for c in children[j]], axis=1)  # (T, C, 3)
        reference = np.stack([rest[c] for c in children[j]])
        world[j] = Rotation.concatenate([Rotation.align_vectors(frame, reference)[0] for frame in seen])
    joints = []
    for j, name in enumerate(names):
        parent = parents[j]
        joint = bvhio.BvhJoint(name, tuple(rest[j]) if parent >= 0 else (0.0, 0.0, 0.0))
        # One rotation cannot point several children exactly: a child of such a joint carries its offset in each
        # frame (position channels), so every position is written exactly.
        moving = parent < 0 or len(children[parent]) > 1
        joint.Channels = (["Xposition", "Yposition", "Zposition"] if moving else []) + ["Zrotation", "Xrotation", "Yrotation"]
        local = world[j] if parent < 0 else world[parent].inv() * world[j]
        if parent < 0:
            offsets = positions[:, j]
        elif moving:
            offsets = world[parent].inv().apply(bones[j])
        else:
            offsets = np.broadcast_to(rest[j], positions[:, j].shape)
        joint.Keyframes = [bvhio.Pose(tuple(p), _glm_quat(q)) for p, q in zip(offsets, local.as_quat())]
        if not children[j]:
            joint.EndSite = type(joint.Offset)(0.0, 0.0, 0.0)
        joints.append(joint)
        if parents[j] >= 0:
            joints[parents[j]].Children.append(joint)
    container = bvhio.BvhContainer(joints[0], len(positions), 1.0 / fps)
    return atomic_write(path, lambda tmp: bvhio.writeBvh(tmp, container, percision=4))


def _turn(rotations: Rotation, positions: np.ndarray) -> np.ndarray:
    """(T,) rotations applied to every joint of (T, J, 3) positions, frame by frame."""
    return np.einsum("tij,tkj->tki", rotations.as_matrix(), positions)


def _direction(vector: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-9 else np.array([0.0, 1.0, 0.0])


def _glm_quat(xyzw: np.ndarray):
    from pyglm import glm

    x, y, z, w = (float(v) for v in xyzw)
    return glm.quat(w, x, y, z)
