import numpy as np
import pytest

from posefix import skeletons
from posefix.errors import PosefixInputError


@pytest.mark.parametrize("name,count", [("cmu38", 38), ("cmu25", 25), ("h36m32", 32), ("h36m22", 22), ("h36m17", 17)])
def test_named_skeletons_have_consistent_trees(name, count):
    skel = skeletons.get(name)
    assert skel.num_joints == count == len(skel.parents) == len(skel.limb_of_joint)
    assert all(-1 <= p < j for j, p in enumerate(skel.parents)), "parents come before children"
    assert set(skel.limb_of_joint) == set(skeletons.LIMBS)


def test_cmu25_is_the_protocol_subset_and_keeps_a_tree():
    skel = skeletons.get("cmu25")
    assert skel.full_indices == (3, 4, 5, 6, 9, 10, 11, 12, 14, 15, 17, 18, 19, 21, 22, 23, 25, 26, 28, 30, 31, 32, 34, 35, 37)
    # The left ankle's parent is the left knee; the left wrist's is the left elbow.
    names = skel.joint_names
    assert names[skel.parents[names.index("lfoot")]] == "ltibia"
    assert names[skel.parents[names.index("lwrist")]] == "lradius"


def test_limbs_and_mirroring():
    skel = skeletons.get("cmu25")
    assert [skel.joint_names[j] for j in skel.limb("right_leg")] == ["rtibia", "rfoot", "rtoes", "rtoes_end"]
    perm = skel.mirror_permutation()
    assert np.array_equal(perm[perm], np.arange(skel.num_joints))
    assert skel.joint_names[perm[skel.joint_names.index("lwrist")]] == "rwrist"


def test_cmu_offsets_are_in_true_millimetres():
    skel = skeletons.get("cmu38")
    femur = np.linalg.norm(skel.offsets_mm[skel.joint_names.index("ltibia")])
    # 7.6 raw ASF units (1/0.45 inch each) = about 429 mm, not the 532 "code units" of the literature.
    assert femur == pytest.approx(np.linalg.norm([2.5972, -7.13576, 0.0]) * 25.4 / 0.45, rel=1e-4)


def test_unknown_skeleton_is_a_clear_error():
    with pytest.raises(PosefixInputError, match="unknown skeleton 'smpl24'.*cmu25"):
        skeletons.get("smpl24")
