import numpy as np
import pytest

from posefix import skeletons
from posefix.corrupt import PATTERNS, check_patterns, corrupt
from posefix.errors import PosefixInputError


@pytest.fixture
def clean(walking):
    return walking.positions[:50]


@pytest.mark.parametrize("pattern", PATTERNS)
def test_patterns_are_seeded_and_nan_marks_missing(clean, pattern):
    a = corrupt(clean, pattern, 7, "cmu25")
    b = corrupt(clean, pattern, 7, "cmu25")
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(np.isnan(a.positions), np.isnan(b.positions))
    assert np.isnan(a.positions[~a.mask]).all() and np.isfinite(a.positions[a.mask]).all()
    assert a.mask.shape == clean.shape[:2]


def test_random_joint_rate(clean):
    rates = [1 - corrupt(clean, "random-joints-0.4", seed, "cmu25").mask.mean() for seed in range(40)]
    assert np.mean(rates) == pytest.approx(0.4, abs=0.02)


def test_leg_arm_only_hides_left_arm_and_right_leg(clean):
    skel = skeletons.get("cmu25")
    mask = corrupt(clean, "leg-arm", 0, "cmu25").mask
    hidden = sorted(set(np.where(~mask)[1]))
    assert set(hidden) <= set(skel.limb("left_arm") + skel.limb("right_leg"))
    assert (~mask[:, skel.limb("right_leg")]).mean() == pytest.approx(0.4, abs=0.1)


def test_structured_leg_is_ten_consecutive_frames_of_the_right_leg(clean):
    skel = skeletons.get("cmu25")
    mask = corrupt(clean, "structured-leg", 3, "cmu25").mask
    missing_frames = np.where(~mask.all(axis=1))[0]
    assert len(missing_frames) == 10 and np.all(np.diff(missing_frames) == 1)
    assert (~mask[missing_frames][:, skel.limb("right_leg")]).all()
    assert mask.sum() == mask.size - 10 * len(skel.limb("right_leg"))


def test_missing_frames_removes_a_fifth_consecutively(clean):
    mask = corrupt(clean, "missing-frames", 1, "cmu25").mask
    gone = np.where(~mask.any(axis=1))[0]
    assert len(gone) == 10 and np.all(np.diff(gone) == 1) and mask[np.setdiff1d(np.arange(50), gone)].all()


def test_gaussian_noise_level_and_leg_dropout(clean):
    out = corrupt(clean, "gauss-50", 2, "cmu25")
    noise = (out.positions - clean)[out.mask]
    assert noise.std() == pytest.approx(50, rel=0.08)
    skel = skeletons.get("cmu25")
    legs = skel.limb("left_leg") + skel.limb("right_leg")
    assert (~out.mask[:, legs]).mean() == pytest.approx(0.5, abs=0.1)
    assert out.mask[:, skel.limb("head")].all()


def test_estimator_noise_is_about_50mm_and_correlated_in_time(clean):
    errors, lag_corr = [], []
    for seed in range(10):
        out = corrupt(clean, "estimator", seed, "cmu25")
        delta = np.where(out.mask[..., None], out.positions - clean, np.nan)
        errors.append(np.nanmedian(np.linalg.norm(delta, axis=-1)))
        a, b = delta[1:, :, 0].ravel(), delta[:-1, :, 0].ravel()
        keep = np.isfinite(a) & np.isfinite(b)
        lag_corr.append(np.corrcoef(a[keep], b[keep])[0, 1])
    assert 30 < np.mean(errors) < 60
    assert np.mean(lag_corr) > 0.7


def test_bad_input(clean):
    with pytest.raises(PosefixInputError, match="unknown corruption"):
        corrupt(clean, "blur", 0, "cmu25")
    broken = clean.copy()
    broken[0, 0] = np.nan
    with pytest.raises(PosefixInputError, match="NaN"):
        corrupt(broken, "leg-arm", 0, "cmu25")


@pytest.mark.parametrize("pattern", ["leg-arm", "structured-leg"])
def test_mirrored_patterns_hide_the_mirror_image_joints(clean, pattern):
    cmu25 = skeletons.get("cmu25")
    protocol = corrupt(clean, pattern, 3, "cmu25")
    mirrored = corrupt(clean, f"{pattern}-mirrored", 3, "cmu25")
    np.testing.assert_array_equal(mirrored.mask, protocol.mask[:, cmu25.mirror_permutation()])
    assert not mirrored.mask[:, cmu25.limb("left_leg")].all() and mirrored.mask[:, cmu25.limb("right_leg")].all()


def test_benchmark_names_are_checked_with_the_choices_listed():
    assert check_patterns(["leg-arm-mirrored", "estimator"]) == ["leg-arm-mirrored", "estimator"]
    with pytest.raises(PosefixInputError, match="unknown corruption left-leg; available: random-joints-0.1.*structured-leg-mirrored"):
        check_patterns(["left-leg"])
    assert "leg-arm-mirrored" not in PATTERNS  # not part of the protocol: never run by default
