"""The gap blend keeps a fitted share of the network's repair over linear interpolation, by joint and gap."""

import numpy as np
import pytest
from pydantic import ValidationError

from posefix import Repairer, skeletons
from posefix.baselines import LinearInterpolation
from posefix.models.gap_blend import GapBlendConfig
from posefix.train.gap_blend import FitGapBlendConfig, choose_shares, fit_gap_blend

SPANS = [0.1, 0.5]


def uniform_blend(share: float, joints: int = 25) -> GapBlendConfig:
    return GapBlendConfig(span_seconds=SPANS, shares=np.full((joints, 2, len(SPANS)), share).tolist())


@pytest.fixture(scope="module")
def shipped():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture(scope="module")
def occluded(walking):
    clean = walking.positions[:50].astype(np.float32)
    mask = np.ones(clean.shape[:2], bool)
    mask[10:30, 10:22] = False  # both arms for 0.8 s
    mask[40:, 3] = False  # a gap at the end
    return clean, mask


def _blended(model: Repairer, blend: GapBlendConfig) -> Repairer:
    inference = [step for step in model.config.inference if step != "end-correction"]
    return Repairer(model.config.model_copy(update={"gap_blend": blend, "inference": inference}), model.network)


def test_the_bins_tell_inside_from_end_gaps_and_spans_in_seconds():
    blend = uniform_blend(1.0, joints=4)
    mask = np.ones((10, 4), bool)
    mask[2:4, 0] = False  # inside, span 3 frames = 0.12 s at 25 fps: the second span bin
    mask[8:, 1] = False  # at the end: span twice the frames since the last observation
    mask[5, 2] = False  # one frame inside: span 2 = 0.08 s, the first bin
    mask[:4, 3] = False  # at the start: 2 * 4 frames = 0.32 s
    index = blend.bins(mask, fps=25.0)
    spans = len(SPANS)
    assert (index[mask] == -1).all()
    assert index[2, 0] == index[3, 0] == 1
    assert index[8, 1] == spans + 0 and index[9, 1] == spans + 1  # at an end: 0.08 s, then 0.16 s
    assert index[5, 2] == 0
    assert index[0, 3] == spans + 1
    assert blend.bins(mask, fps=100.0)[2, 0] == 0  # the same frames are a shorter span at 100 fps


def test_a_blend_that_keeps_nothing_is_linear_interpolation_and_one_that_keeps_all_changes_nothing(shipped, occluded):
    clean, mask = occluded
    values = np.where(mask[..., None], clean, np.nan)
    bare = _blended(shipped, None).repair(values, seed=0, keep_lengths=False).positions
    none_kept = _blended(shipped, uniform_blend(0.0)).repair(values, seed=0, keep_lengths=False).positions
    all_kept = _blended(shipped, uniform_blend(1.0)).repair(values, seed=0, keep_lengths=False).positions
    linear = LinearInterpolation().repair(values).positions
    np.testing.assert_allclose(none_kept, linear, atol=1e-3)
    np.testing.assert_allclose(all_kept, bare, atol=1e-4)
    half = _blended(shipped, uniform_blend(0.5)).repair(values, seed=0, keep_lengths=False).positions
    np.testing.assert_allclose(half, (bare + linear) / 2, atol=1e-3)
    assert np.abs(bare - linear)[~mask].max() > 10  # the network does depart from the interpolation here


def test_noisy_input_is_not_blended(shipped, occluded):
    clean, mask = occluded
    values = np.where(mask[..., None], clean, np.nan)
    conf = np.where(mask, 0.8, 0.0).astype(np.float32)
    bare = _blended(shipped, None).repair(values, confidence=conf, seed=0).positions
    np.testing.assert_array_equal(_blended(shipped, uniform_blend(0.0)).repair(values, confidence=conf, seed=0).positions,
                                  bare)


def test_malformed_blends_are_refused():
    with pytest.raises(ValidationError, match="increasing"):
        GapBlendConfig(span_seconds=[0.5, 0.1], shares=np.ones((2, 2, 2)).tolist())
    with pytest.raises(ValidationError, match=r"shares must be \(joints, 2, 2\)"):
        GapBlendConfig(span_seconds=SPANS, shares=np.ones((2, 2, 3)).tolist())
    with pytest.raises(ValidationError, match=r"\[0, 1\]"):
        GapBlendConfig(span_seconds=SPANS, shares=np.full((2, 2, 2), 1.5).tolist())


def test_the_share_chosen_is_the_one_that_minimises_the_error_and_rare_bins_follow_the_pool():
    rng = np.random.default_rng(0)
    residual = rng.normal(0, 10, (4000, 3))
    departure = residual / 0.3  # the network overshoots: a share of 0.3 is exact
    joint = np.repeat([0, 1], [3990, 10])
    departure[joint == 1] = residual[joint == 1]  # a joint seen 10 times, where all of the network is right
    shares, counts = choose_shares(departure, residual, joint, np.zeros(4000, int), 2, 1, np.linspace(0, 1, 11), 200)
    assert shares[0, 0] == pytest.approx(0.3) and counts.tolist() == [[3990], [10]]
    assert shares[1, 0] < 0.5  # 10 entries weigh less than the pool's 200
    alone, _ = choose_shares(departure, residual, joint, np.zeros(4000, int), 2, 1, np.linspace(0, 1, 11), 1)
    assert alone[1, 0] == pytest.approx(1.0)


def test_a_fitted_blend_beats_both_the_network_and_interpolation_on_the_motion_it_was_fitted_on(data_root, tmp_path):
    out = fit_gap_blend(FitGapBlendConfig(model="cmu25", out=str(tmp_path / "blend"), data=str(data_root),
                                          held_out=["walking/walking_5"], stride=10, draws=2), progress=False)
    model = Repairer.from_pretrained(out)
    assert model.config.gap_blend is not None and "gap-blend" in model.active_steps()
    error = model.config.training["gap_blend"]["error_mm"]
    assert error["blended"] < min(error["linear"], error["network"])
    assert model.end_correction is not None  # the shipped model's correction travels along
    shares = np.asarray(model.config.gap_blend.shares)
    assert shares.shape == (25, 2, 8) and shares.min() < 0.9
    arm = skeletons.get("cmu25").limb("left_arm")
    assert (shares[arm] == shares[arm[0]]).all()  # one share a limb
