import numpy as np
import pytest
import torch

from posefix.baselines import interpolate_missing
from posefix.diffusion import NetworkConfig
from posefix.errors import PosefixInputError
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig


@pytest.fixture(scope="module")
def untrained(walking):
    """A Repairer whose network has its initial (zero) output: it returns the first guess."""
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=100.0, residual_scale_by_span=[30.0] * 51)
    return Repairer(RepairerConfig(network=NetworkConfig(kind="frames", width=32, depth=1, heads=4), normalisation=norm))


@pytest.fixture
def occluded(walking):
    rng = np.random.default_rng(0)
    clean = walking.positions[:50]
    mask = rng.random(clean.shape[:2]) > 0.4
    return clean, np.where(mask[..., None], clean, np.nan), mask


def test_zero_network_returns_the_linear_guess_and_keeps_observed(untrained, occluded):
    clean, values, mask = occluded
    result = untrained.repair(values, steps=1, samples=3, seed=0)  # NaN marks missing
    np.testing.assert_allclose(result.positions, interpolate_missing(values, mask), atol=4.0)
    np.testing.assert_array_equal(result.positions[mask], clean[mask])
    assert result.uncertainty.shape == (50, 25) and (result.uncertainty[mask] == 0).all()
    assert result.samples.shape == (3, 50, 25, 3)


def test_seed_makes_samples_reproducible_and_torch_input_works(untrained, occluded):
    _, values, mask = occluded
    a = untrained.repair(torch.from_numpy(values), torch.from_numpy(mask), steps=5, samples=2, seed=3)
    b = untrained.repair(values, mask, steps=5, samples=2, seed=3)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_denoise_and_confidence_let_observed_joints_move(untrained, occluded):
    clean, values, mask = occluded
    moved = untrained.repair(values, mask, steps=5, samples=1, seed=0, denoise=True).positions
    assert not np.allclose(moved[mask], clean[mask])
    confidence = np.where(mask, 0.5, 0.0).astype(np.float32)
    half = untrained.repair(values, mask, confidence=confidence, steps=5, samples=1, seed=0).positions
    np.testing.assert_allclose(half[mask], 0.5 * clean[mask] + 0.5 * moved[mask], atol=1e-3)


@pytest.mark.parametrize("frames", [2, 20, 130])
def test_any_length_and_batches(untrained, walking, frames):
    clean = np.concatenate([walking.positions] * 2)[:frames]
    values = clean.copy()
    values[::3, 5] = np.nan
    single = untrained.repair(values, steps=2, samples=1, seed=0)
    assert single.positions.shape == (frames, 25, 3) and np.isfinite(single.positions).all()
    batch = untrained.repair(np.stack([values, values]), steps=2, samples=1, seed=0)
    assert batch.positions.shape == (2, frames, 25, 3)


def test_other_frame_rates_are_resampled_and_back(untrained, walking):
    values = walking.positions.copy()
    values[10:20, 3] = np.nan
    out = untrained.repair(values, fps=50.0, steps=1, samples=1, seed=0)
    assert out.positions.shape == values.shape and np.isfinite(out.positions).all()
    np.testing.assert_array_equal(out.positions[:10], walking.positions[:10])


def test_bad_input(untrained, walking):
    with pytest.raises(PosefixInputError, match="nothing to repair"):
        untrained.repair(np.full((50, 25, 3), np.nan))
    with pytest.raises(PosefixInputError, match="22 joints but skeleton 'cmu25'"):
        untrained.repair(walking.positions[:, :22])
    with pytest.raises(PosefixInputError, match="steps must be at least 1"):
        untrained.repair(walking.positions, steps=0)
    with pytest.raises(PosefixInputError, match="at least 2"):
        untrained.repair(walking.positions[:1])


def test_skeleton_mismatch_names_both(untrained, walking):
    with pytest.raises(PosefixInputError, match="'h36m22' but this Repairer was trained on 'cmu25'"):
        untrained.repair(walking.positions, skeleton="h36m22")


def test_edge_gaps_continue_the_motion_unless_the_observation_is_noisy(untrained, walking):
    # With a zero network the repair is the first guess (up to the sampler's leftover noise): a trailing
    # gap continues a straight-line motion; a noisy observation (denoise, or bones that stretch) holds
    # its last value, 25 mm behind by the last frame.
    edge = Repairer(untrained.config.model_copy(update={"edge_decay": 1.0}), untrained.network)
    t = np.arange(50, dtype=np.float32)
    track = walking.positions[:1].repeat(50, 0) + np.stack([5 * t, 0 * t, 0 * t], -1)[:, None]  # the whole body walks
    mask = np.ones((50, 25), bool)
    mask[45:, 7] = False
    values = np.where(mask[..., None], track, np.nan)
    repaired = edge.repair(values, mask, steps=1, samples=1, keep_lengths=False).positions
    np.testing.assert_allclose(repaired[45:, 7], track[45:, 7], atol=4.0)
    held = edge.repair(values, mask, steps=1, samples=1, keep_lengths=False, denoise=True).positions
    np.testing.assert_allclose(held[45:, 7], np.repeat(track[44:45, 7], 5, 0), atol=4.0)
    guesses = edge.first_guess(values[None].repeat(2, 0), mask[None].repeat(2, 0), noisy=np.array([False, True]))
    np.testing.assert_allclose(guesses[0, 49, 7], track[49, 7], atol=1e-3)
    np.testing.assert_allclose(guesses[1, 49, 7], track[44, 7], atol=1e-3)


def test_rigid_guess_puts_the_guess_of_a_long_trailing_gap_back_on_the_bone(untrained, walking):
    from posefix.rigid import RigidLengths

    values = walking.positions[:50].copy()
    bone = float(np.linalg.norm(values[0, 7] - values[0, 6]))  # toe tip to toe, rigid in the data
    mask = np.ones((50, 25), bool)
    mask[38:, 7] = False
    values[~mask] = np.nan
    rigid = RigidLengths(pairs=[(6, 7)], lengths_mm=[bone])
    plain = Repairer(untrained.config.model_copy(update={"edge_decay": 1.0, "rigid": rigid}), untrained.network)
    onto = Repairer(plain.config.model_copy(update={"rigid_guess": True}), untrained.network)
    lengths = [np.linalg.norm(m.first_guess(values[None], mask[None])[0, 38:, 7] - values[38:, 6], axis=-1) for m in (plain, onto)]
    assert np.abs(lengths[0] - bone).max() > 1.0  # a straight-line continuation leaves the bone
    np.testing.assert_allclose(lengths[1], bone, atol=0.05)


def test_windows_missing_mostly_the_untrained_side_are_repaired_mirrored(walking):
    from posefix import skeletons

    skeleton = skeletons.get("cmu25")
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=100.0, residual_scale_by_span=[30.0] * 51)
    config = RepairerConfig(network=NetworkConfig(kind="frames", width=32, depth=1, heads=4), normalisation=norm,
                            occluded_limbs=["right_leg"])
    repairer = Repairer(config)
    mask = np.ones((4, 50, 25), dtype=bool)
    mask[0][10:20, skeleton.limb("left_leg")] = False  # only the mirror image of the trained limb: mirrored
    mask[1][10:20, skeleton.limb("right_leg")] = False  # the trained limb itself
    mask[2][10:20, skeleton.limb("left_leg") + skeleton.limb("right_leg")] = False  # both sides alike
    mask[3][10:20, skeleton.limb("left_leg")] = False  # mostly the mirror image, one trained joint: still mirrored
    mask[3][15, skeleton.limb("right_leg")[0]] = False
    np.testing.assert_array_equal(repairer.mirrored_windows(mask), [True, False, False, True])
    # A forecasting block's frames are hidden on both sides by construction and do not count.
    forecasting = Repairer(config.model_copy(update={"window": 65, "future_frames": 15}))
    hidden_future = np.concatenate([mask, np.zeros((4, 15, 25), dtype=bool)], axis=1)
    np.testing.assert_array_equal(forecasting.mirrored_windows(hidden_future), [True, False, False, True])
    # The repair of a mirrored window, mirrored back, is the repair of the window on the other side.
    clean = walking.positions[:50]
    flipped = skeleton.mirror(clean)
    right = repairer.repair(np.where(mask[1][..., None], flipped, np.nan), mask[1], seed=0).positions
    left = repairer.repair(np.where(mask[0][..., None], clean, np.nan), mask[0], seed=0).positions
    np.testing.assert_allclose(skeleton.mirror(left), right, atol=1e-3)
    with pytest.raises(ValueError, match="unknown limb 'tail'"):
        RepairerConfig(network=config.network, normalisation=norm, occluded_limbs=["tail"])
