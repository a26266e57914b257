"""Outlier jumps are flagged with their reason, and can be repaired as missing (posefix.outliers)."""

import numpy as np
from conftest import run_posefix

from posefix.bench.repair import corrupt_windows
from posefix.io import load, save
from posefix.outliers import find_outliers


def _with_jump(walking):
    positions = walking.positions.copy()
    positions[30:32, 13] += np.array([0.0, 250.0, 0.0], np.float32)  # the left upper arm, two frames 250 mm off
    return positions


def test_a_two_frame_jump_is_flagged_and_clean_motion_is_not(walking):
    clean = find_outliers(walking.positions, np.ones(walking.positions.shape[:2], bool))
    assert not clean.mask.any()
    found = find_outliers(_with_jump(walking), np.ones(walking.positions.shape[:2], bool))
    assert np.argwhere(found.mask).tolist() == [[30, 13], [31, 13]]
    (reason,) = found.reasons("cmu25", fps=25.0)
    assert reason.startswith("lhumerus frames 30-31 (1.20 s): 25") and "median" in reason


def test_the_estimator_corruption_jumps_are_found(walking):
    windows = np.stack([walking.positions[i:i + 50] for i in range(0, 25, 5)])
    observed, mask, jumps = corrupt_windows(np.repeat(windows, 8, axis=0), "estimator", "cmu25", seed=3, jumps=True)
    flagged = find_outliers(observed, mask).mask
    assert jumps.sum() > 10
    assert (flagged & jumps).sum() / jumps.sum() > 0.7 and (flagged & jumps).sum() / flagged.sum() > 0.7


def test_the_command_line_flags_and_with_drop_outliers_repairs_them(walking, tmp_path, capsys):
    source = tmp_path / "jump.npz"
    save(source, walking.with_positions(_with_jump(walking)))
    code, _, err = run_posefix(capsys, "repair", source, "--method", "linear", "-o", tmp_path / "kept.npz")
    assert code == 0 and "outlier: lhumerus frames 30-31" in err
    kept = load(tmp_path / "kept.npz")
    assert kept.extras["outliers"][30:32, 13].all() and kept.extras["outliers"].sum() == 2
    code, _, _ = run_posefix(capsys, "repair", source, "--method", "linear", "--drop-outliers", "-o", tmp_path / "dropped.npz")
    dropped = load(tmp_path / "dropped.npz").positions
    truth = walking.positions[30:32, 13]
    assert np.linalg.norm(dropped[30:32, 13] - truth, axis=-1).max() < 30.0
    assert np.linalg.norm(kept.positions[30:32, 13] - truth, axis=-1).min() > 200.0
