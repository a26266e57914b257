"""Rigid lengths: found in data, measured on an input, enforced on repaired joints only."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posefix.rigid import RigidLengths, enforce_rigid_lengths, find_rigid_lengths, guess_on_rigid_lengths, measured_lengths


def arm_windows(rng, frames=40):
    """Three joints: a still shoulder, an elbow on a 300 mm bone, a wrist anywhere near the elbow."""
    angle = rng.uniform(0, 2 * np.pi, frames)
    shoulder = np.zeros((frames, 3))
    elbow = 300.0 * np.stack([np.cos(angle), np.sin(angle), np.zeros(frames)], axis=-1)
    wrist = elbow + rng.uniform(-250, 250, (frames, 3))
    return np.stack([shoulder, elbow, wrist], axis=1)[None].astype(np.float32)  # (1, T, 3, 3)


def test_finds_only_the_pairs_at_a_fixed_distance(rng):
    rigid = find_rigid_lengths(arm_windows(rng))
    assert rigid.pairs == [(0, 1)]
    assert rigid.lengths_mm == pytest.approx([300.0], abs=1e-3)
    # The still shoulder is a sphere of radius 0; the elbow moves on a sphere around it.
    assert rigid.sphere_joints == [0, 1]
    assert rigid.sphere_radii_mm == pytest.approx([0.0, 300.0], abs=1e-3)
    assert rigid.sphere_centres_mm[1] == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)


def test_a_joint_on_a_fixed_point_sphere_is_moved_onto_it_when_the_sphere_holds():
    rigid = RigidLengths(pairs=[], lengths_mm=[], sphere_joints=[0], sphere_centres_mm=[(0.0, 0.0, 0.0)], sphere_radii_mm=[100.0])
    positions = np.array([[[[0, 130, 0]]]], np.float32)
    out = enforce_rigid_lengths(positions, np.ones((1, 1, 1)), rigid)
    assert out[0, 0, 0] == pytest.approx([0, 100, 0], abs=1e-4)
    unchanged = enforce_rigid_lengths(positions, np.ones((1, 1, 1)), rigid, spheres=np.zeros((1, 1), bool))
    np.testing.assert_array_equal(unchanged, positions)
    lengths, spread, holds = measured_lengths(rigid, positions, np.ones((1, 1, 1), bool))
    assert lengths.shape == (1, 0) and np.isnan(spread[0]) and not holds[0, 0]  # 130 mm from the centre, not 100


def test_a_stretched_free_joint_goes_back_onto_the_bone_and_fixed_joints_stay():
    rigid = RigidLengths(pairs=[(0, 1), (1, 2)], lengths_mm=[100.0, 50.0])
    positions = np.array([[[[0, 0, 0], [130, 0, 0], [190, 0, 0]]]], np.float32)  # (1, 1, 3, 3)
    movable = np.array([[[0.0, 1.0, 0.0]]])  # only the middle joint was repaired
    out = enforce_rigid_lengths(positions, movable, rigid, iterations=200)
    assert out[0, 0, 0] == pytest.approx([0, 0, 0])
    assert out[0, 0, 2] == pytest.approx([190, 0, 0])
    # The bones cannot both be met on a line (100 + 50 < 190): the joint ends between them, on the line.
    assert out[0, 0, 1, 1:] == pytest.approx([0, 0], abs=1e-6)
    assert 100 <= out[0, 0, 1, 0] <= 140
    feasible = np.array([[[[0, 0, 0], [130, 0, 0], [120, 0, 0]]]], np.float32)
    out = enforce_rigid_lengths(feasible, np.array([[[0.0, 1.0, 1.0]]]), rigid, iterations=200)
    assert np.linalg.norm(out[0, 0, 1] - out[0, 0, 0]) == pytest.approx(100.0, abs=1e-3)
    assert np.linalg.norm(out[0, 0, 2] - out[0, 0, 1]) == pytest.approx(50.0, abs=1e-3)


def test_a_pair_with_a_fixed_joint_that_is_not_an_anchor_is_left_alone():
    rigid = RigidLengths(pairs=[(0, 1)], lengths_mm=[100.0])
    positions = np.array([[[[0, 0, 0], [150, 0, 0]]]], np.float32)
    out = enforce_rigid_lengths(positions, np.array([[[0.0, 1.0]]]), rigid, anchors=np.array([[[False, False]]]))
    np.testing.assert_array_equal(out, positions)


def test_measured_lengths_keep_the_subjects_own_proportions_and_flag_noise(rng):
    rigid = find_rigid_lengths(arm_windows(rng))
    taller = arm_windows(rng) * 1.1
    exact = np.ones(taller.shape[:-1], bool)
    lengths, spread, spheres = measured_lengths(rigid, taller, exact)
    assert lengths[0] == pytest.approx([330.0], abs=1e-2)
    assert spread[0] < 0.1
    assert spheres[0].tolist() == [True, False]  # the taller elbow is off the training sphere
    noisy = taller + rng.normal(0, 25, taller.shape)
    _, spread, _ = measured_lengths(rigid, noisy, exact)
    assert spread[0] > 10
    never_seen, spread, spheres = measured_lengths(rigid, taller, np.zeros_like(exact))
    assert never_seen[0] == pytest.approx(rigid.lengths_mm) and np.isnan(spread[0]) and spheres.all()


def test_a_guess_of_a_missing_joint_goes_onto_the_bone_the_input_shows_unless_the_window_is_left():
    rigid = RigidLengths(pairs=[(0, 1)], lengths_mm=[100.0])
    # Two frames: the 120 mm bone of this subject is seen in frame 0; joint 1 is missing in frame 1
    # and its guess (a continuation of fast motion) ran off to 300 mm.
    values = np.array([[[[0, 0, 0], [120, 0, 0]], [[0, 0, 0], [np.nan] * 3]]], np.float32)
    seen = np.array([[[True, True], [True, False]]])
    guess = np.nan_to_num(values).copy()
    guess[0, 1, 1] = (0, 300, 0)
    out = guess_on_rigid_lengths(guess, values, seen, rigid)
    assert out[0, 1, 1] == pytest.approx([0, 120, 0], abs=1e-3)  # the subject's own length, not the training one
    np.testing.assert_array_equal(out[0, 0], guess[0, 0])  # seen joints do not move
    np.testing.assert_array_equal(guess_on_rigid_lengths(guess, values, seen, rigid, leave=np.array([True])), guess)


@settings(max_examples=60, deadline=None)
@given(frames=st.integers(1, 12), seed=st.integers(0, 2**16), seen_rate=st.floats(0.0, 1.0))
def test_measured_lengths_are_the_medians_over_the_exactly_seen_frames(frames, seed, seen_rate):
    rng = np.random.default_rng(seed)
    rigid = RigidLengths(pairs=[(0, 1), (1, 2), (0, 2)], lengths_mm=[100.0, 200.0, 250.0], sphere_joints=[1],
                         sphere_centres_mm=[(0.0, 0.0, 0.0)], sphere_radii_mm=[300.0])
    positions = rng.normal(0, 200, (2, frames, 3, 3)).astype(np.float32)
    exact = rng.random((2, frames, 3)) < seen_rate
    lengths, spread, holds = measured_lengths(rigid, positions, exact)
    a, b = rigid.pair_index.T
    distance = np.linalg.norm(positions[..., b, :] - positions[..., a, :], axis=-1)
    seen = np.where(exact[..., a] & exact[..., b], distance, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(seen, axis=1)
        expected_spread = np.nanmedian(np.nanstd(seen, axis=1), axis=1)
        off = np.nanmedian(np.where(exact[..., [1]], np.abs(np.linalg.norm(positions[..., [1], :], axis=-1) - 300.0), np.nan), axis=1)
    np.testing.assert_allclose(lengths, np.where(np.isnan(expected), rigid.lengths_mm, expected), rtol=1e-6)
    np.testing.assert_allclose(spread, expected_spread, rtol=1e-5, atol=1e-4)
    assert holds.tolist() == (~(off > 5.0)).tolist()
