"""The smoothing baselines (Savitzky-Golay, One-Euro) and the acceleration error."""

import numpy as np
import pytest

from posefix import Pipeline
from posefix.baselines import LinearInterpolation
from posefix.errors import PosefixInputError
from posefix.metrics import acceleration_error, joint_errors
from posefix.smoothing import OneEuro, SavitzkyGolay


def _quadratic(frames=30, joints=25):
    t = np.arange(frames, dtype=np.float64)[:, None, None]
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(size=(1, joints, 3)) for _ in range(3))
    return (a * 0.5 * t**2 + b * 10 * t + c * 100).astype(np.float32)


def test_savitzky_golay_of_order_two_keeps_a_quadratic_motion():
    motion = _quadratic()
    out = SavitzkyGolay().repair(motion, denoise=True).positions
    np.testing.assert_allclose(out, motion, atol=2e-2)


def test_without_denoise_the_smoothers_are_linear_interpolation(walking):
    holes = walking.positions[:40].copy()
    holes[5:15, 3] = np.nan
    expected = LinearInterpolation().repair(holes).positions
    for stage in (SavitzkyGolay(), OneEuro()):
        np.testing.assert_allclose(stage.repair(holes, fps=25).positions, expected, atol=1e-4)


# Measured on the sample walk with 20 mm white noise: Savitzky-Golay 0.61 / 0.25 of the input's error /
# acceleration error, the causal One-Euro 0.88 / 0.33 (it lags the motion).
@pytest.mark.parametrize("stage, error_ratio, jitter_ratio", [(SavitzkyGolay(), 0.65, 0.3), (OneEuro(), 0.92, 0.4)],
                         ids=["savitzky-golay", "one-euro"])
def test_smoothing_lowers_the_error_and_the_jitter_of_noisy_motion(stage, error_ratio, jitter_ratio, walking):
    clean = walking.positions[:100].astype(np.float64)
    noisy = clean + np.random.default_rng(1).normal(0, 20, clean.shape)
    out = Pipeline(pre=stage)(noisy.astype(np.float32), fps=25, repair_options={"denoise": True}).repaired
    assert joint_errors(out, clean).mean() < error_ratio * joint_errors(noisy, clean).mean()
    assert acceleration_error(out, clean) < jitter_ratio * acceleration_error(noisy, clean)


def test_one_euro_is_causal_and_needs_the_rate(walking):
    clean = walking.positions[:60]
    changed = clean.copy()
    changed[40:] += 50.0
    a = OneEuro().repair(clean, fps=25, denoise=True).positions
    b = OneEuro().repair(changed, fps=25, denoise=True).positions
    np.testing.assert_array_equal(a[:40], b[:40])
    assert not np.allclose(a[40:], b[40:])
    with pytest.raises(PosefixInputError, match="frame rate"):
        OneEuro().repair(clean, denoise=True)
    np.testing.assert_array_equal(OneEuro(fps=25).repair(clean, denoise=True).positions, a)


def test_short_sequences_and_bad_settings():
    motion = _quadratic(frames=4)
    np.testing.assert_allclose(SavitzkyGolay().repair(motion, denoise=True).positions, motion, atol=1e-2)
    for bad in (dict(window=6), dict(window=1), dict(order=7), dict(window=7.0)):
        with pytest.raises(PosefixInputError, match="Savitzky-Golay"):
            SavitzkyGolay(**bad)
    for bad in (dict(min_cutoff=0), dict(beta=-1), dict(derivative_cutoff=float("nan"))):
        with pytest.raises(PosefixInputError, match="One-Euro"):
            OneEuro(**bad)


def test_acceleration_error_is_the_second_difference_gap():
    target = np.zeros((10, 2, 3))
    pred = target.copy()
    pred[:, 0, 1] = 1.5 * np.arange(10) ** 2  # second difference 3 mm/frame^2 on one of two joints
    assert acceleration_error(pred, target) == pytest.approx(1.5)
    where = np.ones((10, 2), bool)
    where[:, 1] = False
    assert acceleration_error(pred, target, where) == pytest.approx(3.0)


def test_the_command_line_smooths_a_noisy_file(tmp_path, capsys, walking):
    from conftest import run_posefix

    from posefix.io import load, save

    noisy = walking.positions + np.random.default_rng(2).normal(0, 20, walking.positions.shape).astype(np.float32)
    source = tmp_path / "noisy.npz"
    save(source, walking.with_positions(noisy))
    code, out, _ = run_posefix(capsys, "repair", source, "--method", "savitzky-golay", "--denoise", "-o", tmp_path / "s.npz")
    assert code == 0 and "savitzky-golay" in out
    smoothed = load(tmp_path / "s.npz").positions
    assert joint_errors(smoothed, walking.positions).mean() < 0.7 * joint_errors(noisy, walking.positions).mean()
