import numpy as np
import pytest

from posefix import metrics, skeletons


def test_r_ade_counts_only_missing_joints():
    target = np.zeros((1, 4, 2, 3))
    pred = target.copy()
    pred[0, 1, 0] = [3, 4, 0]  # 5 mm off, missing
    pred[0, 2, 1] = [100, 0, 0]  # 100 mm off, observed: ignored
    missing = np.zeros((1, 4, 2), bool)
    missing[0, 1, 0] = missing[0, 3, 1] = True
    assert metrics.r_ade(pred, target, missing) == pytest.approx(2.5)


def test_mpjpe_at_horizons_ade_fde():
    target = np.zeros((2, 25, 3, 3))
    pred = target.copy()
    pred[..., 0] = np.arange(1, 26)[None, :, None]  # error grows 1 mm per frame
    at = metrics.mpjpe_at(pred, target)
    assert list(at) == [80, 160, 320, 400, 560, 720, 880, 1000]
    assert at[80] == pytest.approx(2) and at[1000] == pytest.approx(25)
    assert metrics.ade(pred, target) == pytest.approx(13) and metrics.fde(pred, target) == pytest.approx(25)


def test_literature_mpjpe_pastes_subset_and_duplicates():
    rng = np.random.default_rng(0)
    target = rng.normal(size=(1, 3, 38, 3))
    ignore, equal = skeletons.evaluation_lists("cmu38")
    target[..., ignore, :] = target[..., equal, :]
    subset = list(skeletons.get("cmu25").full_indices)
    pred = target[..., subset, :] + np.array([1.0, 0, 0])
    per_frame = metrics.literature_mpjpe_per_frame(pred, target, "cmu25")
    # 25 joints off by 1, plus the 7 duplicates, which copy kept (and so shifted) joints.
    off = 25 + sum(1 for e in equal if e in subset)
    np.testing.assert_allclose(per_frame, off / 38)
