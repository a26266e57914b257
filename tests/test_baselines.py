import numpy as np
import pytest

from posefix.baselines import LinearInterpolation, PCACompletion, interpolate_missing, rank_k_projection
from posefix.errors import PosefixInputError


def test_linear_interpolation_is_exact_on_linear_motion_and_holds_edges():
    t = np.arange(10, dtype=float)
    positions = np.stack([t, 2 * t, 3 * t], -1)[:, None].repeat(2, 1)
    mask = np.ones((10, 2), bool)
    mask[[0, 1, 4, 5, 9], 0] = False
    filled = interpolate_missing(np.where(mask[..., None], positions, np.nan), mask)
    np.testing.assert_allclose(filled[2:9, 0], positions[2:9, 0])
    np.testing.assert_allclose(filled[[0, 1], 0], positions[[2, 2], 0])  # start held
    np.testing.assert_allclose(filled[9, 0], positions[8, 0])  # end held


def test_joint_never_seen_gets_a_finite_guess_and_nothing_seen_is_an_error():
    positions = np.ones((5, 3, 3))
    mask = np.ones((5, 3), bool)
    mask[:, 1] = False
    assert np.isfinite(interpolate_missing(positions, mask)).all()
    with pytest.raises(PosefixInputError, match="nothing to repair"):
        interpolate_missing(positions, np.zeros((5, 3), bool))


def test_pca_completion_recovers_low_rank_motion(walking):
    rng = np.random.default_rng(0)
    clean = walking.positions[:50]
    mask = rng.random(clean.shape[:2]) > 0.3
    corrupted = np.where(mask[..., None], clean, np.nan)
    pca = PCACompletion().repair(corrupted, mask).positions
    linear = LinearInterpolation().repair(corrupted, mask).positions
    err = lambda x: np.linalg.norm(x - clean, axis=-1)[~mask].mean()  # noqa: E731
    assert err(pca) < err(linear)
    np.testing.assert_array_equal(pca[mask], clean[mask])  # observed joints kept exactly


@pytest.mark.parametrize("shape", [(4, 50, 75), (3, 90, 30)])
def test_rank_k_projection_equals_the_truncated_svd_for_wide_and_tall_windows(shape):
    matrices = np.random.default_rng(0).normal(size=shape)
    u, s, vt = np.linalg.svd(matrices, full_matrices=False)
    truncated = (u[..., :12] * s[:, None, :12]) @ vt[:, :12]
    np.testing.assert_allclose(rank_k_projection(matrices, 12), truncated, atol=1e-9)
    assert np.linalg.matrix_rank(rank_k_projection(matrices, 12)[0]) == 12


def test_extrapolate_future_continues_the_last_step_with_decay():
    from posefix.baselines import extrapolate_future

    track = np.zeros((1, 8, 1, 3), np.float32)
    track[0, :5, 0, 0] = [0, 10, 20, 30, 40]  # 10 mm per frame, then 3 future frames
    held = extrapolate_future(track, 3, decay=1.0)
    np.testing.assert_allclose(held[0, 5:, 0, 0], [50, 60, 70])
    damped = extrapolate_future(track, 3, decay=0.5)
    np.testing.assert_allclose(damped[0, 5:, 0, 0], [45, 47.5, 48.75])
    assert np.array_equal(damped[:, :5], track[:, :5])


def test_first_guess_continues_the_motion_into_the_gaps_at_both_ends():
    from posefix.baselines import first_guess

    t = np.arange(8, dtype=np.float32)
    positions = np.stack([10 * t, 0 * t, 0 * t], -1)[:, None].repeat(3, 1)  # 10 mm per frame along x
    mask = np.ones((8, 3), bool)
    mask[:2, 0] = False  # leading gap
    mask[5:, 0] = False  # trailing gap
    mask[3, 1] = False  # interior gap
    mask[:, 2] = False
    mask[4, 2] = True  # seen once: nothing to take a velocity from
    observed = np.where(mask[..., None], positions, np.nan)
    held = first_guess(observed, mask)
    np.testing.assert_allclose(held[:, 0, 0], [20, 20, 20, 30, 40, 40, 40, 40])
    constant = first_guess(observed, mask, edge_decay=1.0)
    np.testing.assert_allclose(constant[:, 0, 0], 10 * t)
    np.testing.assert_allclose(constant[:, 1], held[:, 1])  # interior gaps are still interpolated
    np.testing.assert_allclose(constant[:, 2, 0], 40)  # one observation: held
    damped = first_guess(observed, mask, edge_decay=0.5)
    np.testing.assert_allclose(damped[5:, 0, 0], [45, 47.5, 48.75])
    np.testing.assert_allclose(damped[:2, 0, 0], [12.5, 15])
    batch = first_guess(observed[None].repeat(2, 0), mask[None].repeat(2, 0), edge_decay=0.5)
    np.testing.assert_allclose(batch[1], damped)  # any leading batch shape
