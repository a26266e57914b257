"""Named skeletons: joint names, parents, limbs and left/right pairs.

Full skeletons (``cmu38``, ``h36m32``) carry bone offsets in millimetres for
forward kinematics. Subsets (``cmu25``, ``h36m22``, ``h36m17``) keep a list of
joints of their full skeleton; their parent of a joint is its nearest kept
ancestor, so the tree stays a tree after dropping joints.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

import numpy as np

from posefix.errors import PosefixInputError

# One raw ASF length unit is 1/0.45 inch; the CMU offsets in the data are 70x raw.
MM_PER_ASF_UNIT = 25.4 / 0.45
CMU_CODE_UNIT_MM = MM_PER_ASF_UNIT / 70.0

LIMBS = ("left_arm", "right_arm", "left_leg", "right_leg", "torso", "head")

_CMU_LIMB_OF_NAME = {
    "hipjoint": "leg", "femur": "leg", "tibia": "leg", "foot": "leg", "toes": "leg", "toes_end": "leg",
    "clavicle": "arm", "humerus": "arm", "radius": "arm", "wrist": "arm", "hand": "arm",
    "fingers": "arm", "fingers_end": "arm", "thumb": "arm", "thumb_end": "arm",
    "root": "torso", "lowerback": "torso", "upperback": "torso", "thorax": "torso",
    "lowerneck": "head", "upperneck": "head", "head": "head", "head_end": "head",
}
_H36M_LIMB_OF_NAME = {
    "UpLeg": "leg", "Leg": "leg", "Foot": "leg", "ToeBase": "leg",
    "Shoulder": "arm", "Arm": "arm", "ForeArm": "arm", "Hand": "arm", "HandThumb": "arm",
    "_Wrist_End": "arm", "Hips": "torso", "Spine": "torso", "Spine1": "torso",
    "Neck": "head", "Head": "head",
}


@dataclass(frozen=True)
class Skeleton:
    """A named skeleton. ``parents[j] == -1`` marks a joint with no kept parent."""

    name: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    limb_of_joint: tuple[str, ...]
    full: str
    full_indices: tuple[int, ...]
    offsets_mm: np.ndarray | None = field(default=None, compare=False, repr=False)
    expmap_columns: tuple[tuple[int, int, int], ...] | None = field(default=None, compare=False, repr=False)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def limb(self, limb: str) -> list[int]:
        """Indices of the joints of one limb (see ``LIMBS``)."""
        if limb not in LIMBS:
            raise PosefixInputError(f"unknown limb {limb!r}; choose one of {', '.join(LIMBS)}")
        return [j for j, name in enumerate(self.limb_of_joint) if name == limb]

    def limbs(self, limbs) -> list[int]:
        """Indices of the joints of several limbs, limb by limb."""
        return [j for limb in limbs for j in self.limb(limb)]

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) pairs, for drawing and bone-length checks."""
        return [(p, j) for j, p in enumerate(self.parents) if p >= 0]

    def display_bones(self) -> list[tuple[int, int]]:
        """Bones plus a link from the first torso joint to each other parentless joint
        (subsets drop the hips, which would leave the legs floating in pictures)."""
        torso = self.limb("torso")
        anchor = torso[0] if torso else 0
        extra = [(anchor, j) for j, p in enumerate(self.parents) if p < 0 and j != anchor]
        return self.bones() + extra

    def mirror(self, positions: np.ndarray) -> np.ndarray:
        """Positions (..., J, 3) reflected left to right: sides swapped and x negated (a copy)."""
        out = np.asarray(positions)[..., self.mirror_permutation(), :].copy()
        out[..., 0] *= -1
        return out

    def mirror_permutation(self) -> np.ndarray:
        """Index array that swaps left and right joints (use with x negated)."""
        return np.array(_mirror_permutation(self.joint_names))


@lru_cache(maxsize=None)
def _mirror_permutation(joint_names: tuple[str, ...]) -> tuple[int, ...]:
    swapped = {_swap_side(name): j for j, name in enumerate(joint_names)}
    return tuple(swapped.get(name, j) for j, name in enumerate(joint_names))


def _swap_side(name: str) -> str:
    for a, b in (("Left", "Right"), ("Right", "Left"), ("L_", "R_"), ("R_", "L_")):
        if name.startswith(a):
            return b + name[len(a):]
    if name[:1] in "lr" and name[1:] in _CMU_LIMB_OF_NAME:
        return {"l": "r", "r": "l"}[name[0]] + name[1:]
    return name


def _side(name: str) -> str:
    if name.startswith(("Left", "L_")) or (name[:1] == "l" and name[1:] in _CMU_LIMB_OF_NAME):
        return "left"
    if name.startswith(("Right", "R_")) or (name[:1] == "r" and name[1:] in _CMU_LIMB_OF_NAME):
        return "right"
    return ""


def _limb_of(name: str) -> str | None:
    bare = name
    for prefix in ("Left", "Right", "L", "R"):
        if name.startswith(prefix) and name[len(prefix):] in _H36M_LIMB_OF_NAME:
            bare = name[len(prefix):]
            break
    else:
        if name[:1] in "lr" and name[1:] in _CMU_LIMB_OF_NAME:
            bare = name[1:]
    part = _CMU_LIMB_OF_NAME.get(bare) or _H36M_LIMB_OF_NAME.get(bare)
    if part in ("arm", "leg"):
        return f"{_side(name)}_{part}"
    return part


def _limbs_of_tree(names: list[str], parents: list[int]) -> list[str]:
    # End sites ("Site", "*_end") take the limb of their parent.
    limbs: list[str] = []
    for j, name in enumerate(names):
        limb = _limb_of(name)
        limbs.append(limb if limb is not None else limbs[parents[j]])
    return limbs


@lru_cache(maxsize=None)
def _load_json(name: str) -> dict:
    return json.loads(resources.files("posefix.skeletons").joinpath(f"{name}.json").read_text())


def _full_skeleton(name: str) -> Skeleton:
    data = _load_json(name)
    names = list(data["joint_names"])
    if name == "h36m32":
        # The 32 names repeat "Site"; make them unique by their parent's name.
        names = [f"{names[data['parents'][j]]}_Site" if n == "Site" else n for j, n in enumerate(names)]
    scale = CMU_CODE_UNIT_MM if name == "cmu38" else 1.0
    parents = list(data["parents"])
    return Skeleton(
        name=name,
        joint_names=tuple(names),
        parents=tuple(parents),
        limb_of_joint=tuple(_limbs_of_tree(names, parents)),
        full=name,
        full_indices=tuple(range(len(names))),
        offsets_mm=np.asarray(data["offsets"], dtype=np.float64) * scale,
        expmap_columns=tuple(tuple(c) for c in data["expmap_columns"]),
    )


def _subset(name: str, full: Skeleton, keep: list[int]) -> Skeleton:
    kept = {orig: new for new, orig in enumerate(keep)}
    parents = []
    for orig in keep:
        p = full.parents[orig]
        while p >= 0 and p not in kept:
            p = full.parents[p]
        parents.append(kept[p] if p >= 0 else -1)
    return Skeleton(
        name=name,
        joint_names=tuple(full.joint_names[j] for j in keep),
        parents=tuple(parents),
        limb_of_joint=tuple(full.limb_of_joint[j] for j in keep),
        full=full.name,
        full_indices=tuple(keep),
    )


@lru_cache(maxsize=None)
def get(name: str) -> Skeleton:
    """The skeleton called ``name`` (one of ``names()``)."""
    if name in ("cmu38", "h36m32"):
        return _full_skeleton(name)
    subsets = {"cmu25": ("cmu38", "subset_25"), "h36m22": ("h36m32", "subset_22"), "h36m17": ("h36m32", "subset_17")}
    if name not in subsets:
        raise PosefixInputError(f"unknown skeleton {name!r}; known skeletons: {', '.join(names())}")
    full_name, key = subsets[name]
    return _subset(name, get(full_name), list(_load_json(full_name)[key]))


def names() -> list[str]:
    return ["cmu38", "cmu25", "h36m32", "h36m22", "h36m17"]


def evaluation_lists(full_name: str) -> tuple[list[int], list[int]]:
    """The literature's (ignore, equal) joint lists for the full skeleton (protocol P2)."""
    data = _load_json(full_name)
    return list(data["eval_ignore"]), list(data["eval_equal"])


def native_fps(full_name: str) -> float:
    return float(_load_json(full_name)["fps_of_files"])
