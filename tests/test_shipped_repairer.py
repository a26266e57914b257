"""The shipped Repairer beats the baselines on real P1 test windows (a quick subset)."""

import numpy as np
import pytest

from posefix.baselines import LinearInterpolation, PCACompletion
from posefix.bench.protocols import p1_windows
from posefix.bench.repair import run_repair_bench
from posefix.models import Repairer


@pytest.fixture(scope="module")
def records(data_root):
    windows = p1_windows(data_root, task="repair", quick=True)
    methods = {"linear-interp": LinearInterpolation(), "pca": PCACompletion(), "repairer": Repairer.from_pretrained("cmu25")}
    return run_repair_bench(windows, methods, patterns=["random-joints-0.4", "leg-arm", "gauss-50"], samples=3)


def value(records, method, pattern, metric="r-ADE"):
    return next(r.value for r in records if r.method == method and r.corruption == pattern and r.metric == metric)


@pytest.mark.parametrize("pattern", ["random-joints-0.4", "leg-arm"])
def test_repairer_beats_both_baselines(records, pattern):
    best_baseline = min(value(records, "linear-interp", pattern), value(records, "pca", pattern))
    assert value(records, "repairer", pattern) < best_baseline


def test_oracle_rows_are_labelled_apart_from_deployable_ones(records):
    oracle = [r for r in records if r.method.startswith("repairer oracle")]
    assert oracle and all(r.kind == "oracle best-of-3" for r in oracle)
    assert all(r.kind == "deployable" for r in records if r.method == "repairer")
    assert value(records, "repairer oracle best-of-3", "leg-arm") < value(records, "linear-interp", "leg-arm")


def test_denoise_mode_lowers_the_error_on_noisy_observed_joints(records):
    before = value(records, "input (no repair)", "gauss-50", "observed error")
    after = value(records, "repairer (denoise)", "gauss-50", "observed error")
    assert after < before
    assert np.isfinite(value(records, "repairer (denoise)", "gauss-50"))


def test_repaired_joints_keep_the_rigid_lengths_and_observed_joints_stay(data_root, rng):
    from posefix.corrupt import corrupt

    repairer = Repairer.from_pretrained("cmu25")
    window = p1_windows(data_root, task="repair", quick=True).windows[3]
    broken = corrupt(window, "random-joints-0.4", rng, "cmu25")
    rigid = repairer.config.rigid
    a, b = np.array(rigid.pairs).T

    repaired_pair = ~broken.mask[:, a] | ~broken.mask[:, b]

    def stretch(positions):  # mm, over the pairs with a repaired end
        return np.abs(np.linalg.norm(positions[:, b] - positions[:, a], axis=-1) - np.array(rigid.lengths_mm))[repaired_pair]

    kept = repairer.repair(broken.positions, broken.mask, seed=0)
    free = repairer.repair(broken.positions, broken.mask, seed=0, keep_lengths=False)
    np.testing.assert_array_equal(kept.positions[broken.mask], window[broken.mask])
    assert stretch(kept.positions).mean() < 0.2 < 1.0 < stretch(free.positions).mean()
    np.testing.assert_allclose(kept.uncertainty, free.uncertainty, atol=1e-3)
    error = lambda result: np.linalg.norm(result.positions - window, axis=-1)[~broken.mask].mean()  # noqa: E731
    assert error(kept) < error(free)


def test_last_frame_is_scored_apart_and_is_the_hardest(records):
    # The last frame has no later observation: it is harder than the window on average, and still
    # better repaired than by holding the last observation (what linear interpolation does there).
    for pattern in ("random-joints-0.4", "leg-arm"):
        last = value(records, "repairer", pattern, "r-ADE last frame")
        assert value(records, "repairer", pattern) < last < value(records, "linear-interp", pattern, "r-ADE last frame")


def test_an_occluded_left_leg_is_repaired_as_well_as_a_right_one(data_root):
    # Training hid whole limbs on the left arm and right leg only; the mirrored gap is repaired mirrored.
    from posefix.bench.repair import corrupt_windows
    from posefix.metrics import r_ade

    repairer = Repairer.from_pretrained("cmu25")
    assert repairer.config.occluded_limbs == ["left_arm", "right_leg"]
    unmirrored = Repairer(repairer.config.model_copy(update={"occluded_limbs": None}), repairer.network)
    unmirrored.end_correction = repairer.end_correction
    windows = p1_windows(data_root, task="repair", quick=True).windows
    _, right = corrupt_windows(windows, "structured-leg", "cmu25", seed=0)
    _, left = corrupt_windows(windows, "structured-leg-mirrored", "cmu25", seed=0)

    def error(model, mask):
        return r_ade(model.repair(np.where(mask[..., None], windows, np.nan), mask, seed=0).positions, windows, ~mask)

    assert repairer.mirrored_windows(left).all() and not repairer.mirrored_windows(right).any()
    assert error(repairer, left) < 1.2 * error(repairer, right)
    assert error(unmirrored, left) > 1.4 * error(repairer, left)
    np.testing.assert_array_equal(repairer.repair(np.where(right[..., None], windows, np.nan), right, seed=0).positions,
                                  unmirrored.repair(np.where(right[..., None], windows, np.nan), right, seed=0).positions)
