"""The shipped Repairer at any frame rate and length: no observation lost, never far behind linear interpolation.

Real CMU motion from a train-split file read at each rate (cmu25, mm); for a model that repairs in the pelvis frame,
Human3.6M's validation subject (h36m17).
"""

import numpy as np
import pytest

from posefix import skeletons
from posefix.baselines import LinearInterpolation
from posefix.io import read_expmap
from posefix.metrics import r_ade
from posefix.models import Repairer

from conftest import unpack_h36m

RATES = [10, 24, 30, 50, 60, 100, 120]


@pytest.fixture(scope="module")
def repairer():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture(scope="module")
def motion(data_root):
    path = data_root / "train" / "walking_extra" / "walking_24.txt"
    return {fps: read_expmap(path, fps=fps, skeleton="cmu25").positions[: int(4 * fps)] for fps in RATES + [25]}


def errors(repairer, clean, mask, fps):
    values = np.where(mask[..., None], clean, np.nan)
    repaired = repairer.repair(values, mask, fps=fps, seed=0).positions
    assert repaired.shape == clean.shape and np.isfinite(repaired).all()
    np.testing.assert_array_equal(repaired[mask], clean[mask])  # observed joints kept exactly
    linear = LinearInterpolation().repair(values, mask).positions
    return r_ade(repaired, clean, ~mask), r_ade(linear, clean, ~mask)


def every_other_frame(clean):
    mask = np.ones(clean.shape[:2], bool)
    mask[::2, 5] = False  # one joint hidden on even frames
    return mask


def alternating_halves(clean):
    mask = np.ones(clean.shape[:2], bool)
    mask[::2, :12], mask[1::2, 12:] = False, False
    return mask


def long_block(clean, fps):
    mask = np.ones(clean.shape[:2], bool)
    mask[int(fps): int(3 * fps)] = False  # every joint, for 2 s inside the sequence
    return mask


def both_arms(clean, fps):
    mask = np.ones(clean.shape[:2], bool)
    arms = skeletons.get("cmu25").limbs(["left_arm", "right_arm"])
    for start in (1.0, 3.2):  # 0.8 s inside the sequence and 0.8 s up to its last frame
        mask[int(start * fps): int((start + 0.8) * fps)][:, arms] = False
    return mask


@pytest.mark.parametrize("fps", RATES + [25])
@pytest.mark.parametrize("pattern", ["every-other-frame", "alternating-halves", "long-block", "both-arms"])
def test_any_rate_is_never_far_behind_linear_interpolation(repairer, motion, fps, pattern):
    clean = motion[fps]
    masks = {"every-other-frame": every_other_frame, "alternating-halves": alternating_halves,
             "long-block": lambda c: long_block(c, fps), "both-arms": lambda c: both_arms(c, fps)}
    mask = masks[pattern](clean)
    ours, linear = errors(repairer, clean, mask, fps)
    assert ours <= 1.1 * linear, f"{pattern} at {fps} fps: {ours:.2f} mm against linear {linear:.2f}"


def test_a_fully_missing_run_longer_than_a_window_is_repaired(repairer, motion):
    clean = motion[25]
    mask = np.ones(clean.shape[:2], bool)
    mask[20:80] = False  # 60 frames, more than the 50-frame window
    ours, linear = errors(repairer, clean, mask, 25)
    assert ours <= 1.1 * linear


@pytest.mark.parametrize(("frames", "fps"), [(2, 30), (2, 50), (3, 60), (5, 120), (2, 10), (2, 120)])
def test_short_complete_sequences_at_any_rate_come_back_unchanged(repairer, motion, frames, fps):
    clean = motion[fps if fps in motion else 25][:frames]
    out = repairer.repair(clean, fps=fps, seed=0)
    np.testing.assert_array_equal(out.positions, clean)


@pytest.mark.parametrize(("frames", "fps"), [(2, 30), (3, 60), (5, 120), (4, 10)])
def test_short_sequences_with_a_missing_joint_at_any_rate(repairer, motion, frames, fps):
    clean = motion[fps][:frames]
    mask = np.ones(clean.shape[:2], bool)
    mask[-1, 7] = False
    values = np.where(mask[..., None], clean, np.nan)
    out = repairer.repair(values, fps=fps, seed=0).positions
    assert np.isfinite(out).all()
    np.testing.assert_array_equal(out[mask], clean[mask])
    assert np.linalg.norm(out[-1, 7] - clean[-1, 7]) < 100.0


@pytest.fixture(scope="module")
def h36m17_motion(tmp_path_factory):
    path = unpack_h36m(tmp_path_factory.mktemp("h36m"), "S11") / "S11" / "walking_1.txt"
    return {fps: read_expmap(path, fps=fps, skeleton="h36m17", format="h36m").positions[: int(4 * fps)]
            for fps in RATES + [25]}


@pytest.mark.parametrize("fps", RATES + [25])
def test_a_pelvis_frame_model_keeps_its_repair_at_any_rate(h36m17_motion, fps):
    # Above 1.667 times the model's rate, short gaps are bridged and kept like observations: they must come back
    # turned out of the pelvis frame, not be taken from the (missing) input.
    clean = h36m17_motion[fps]
    mask = np.random.default_rng(fps).random(clean.shape[:2]) > 0.2
    ours, linear = errors(Repairer.from_pretrained("h36m17"), clean, mask, fps)
    assert ours <= 1.1 * linear, f"random joints at {fps} fps: {ours:.2f} mm against linear {linear:.2f}"
