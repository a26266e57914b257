"""The shipped h36m17 Repairer on Human3.6M's validation subject (S11, never trained on), as it comes and from a camera."""

import numpy as np
import pytest
from conftest import unpack_h36m
from scipy.spatial.transform import Rotation

from posefix.baselines import LinearInterpolation
from posefix.bench.repair import corrupt_windows
from posefix.io.expmap import read_expmap
from posefix.metrics import joint_errors
from posefix.models import Repairer


@pytest.fixture(scope="module")
def windows(tmp_path_factory):
    root = unpack_h36m(tmp_path_factory.mktemp("h36m"), "S11")
    motion = [read_expmap(root / "S11" / f"{action}_1.txt", fps=25.0, skeleton="h36m17").positions
              for action in ("walking", "eating", "phoning", "sitting")]
    return np.stack([m[i:i + 25] for m in motion for i in range(0, 400, 50)]).astype(np.float32)


def test_the_shipped_h36m17_repairer_beats_interpolation_from_any_camera(windows):
    repairer = Repairer.from_pretrained("h36m17")
    assert repairer.config.window == 25 and repairer.active_steps()[0] == "body-frame"
    holes, mask = corrupt_windows(windows, "random-joints-0.4", "h36m17", seed=0)
    turns = Rotation.random(len(windows), random_state=1).as_matrix().astype(np.float32)
    turned_truth = np.einsum("nij,ntkj->ntki", turns, windows)
    turned = np.where(mask[..., None], turned_truth, np.nan)
    linear = joint_errors(LinearInterpolation().repair(holes, mask).positions, windows)[~mask].mean()
    as_it_comes = joint_errors(repairer.repair(holes, mask, seed=0).positions, windows)[~mask].mean()
    from_cameras = joint_errors(repairer.repair(turned, mask, seed=0).positions, turned_truth)[~mask].mean()
    assert as_it_comes < 0.8 * linear and from_cameras < 0.8 * linear
    # The frame found from hips and spine is a few degrees off the exact one (the spine bends): 2.55 vs 3.02 mm measured.
    assert from_cameras < 1.3 * as_it_comes


def test_the_shipped_h36m22_repairer_beats_interpolation_on_held_out_motion(tmp_path_factory):
    root = unpack_h36m(tmp_path_factory.mktemp("h36m22"), "S11")
    motion = [read_expmap(root / "S11" / f"{action}_1.txt", fps=25.0, skeleton="h36m22").positions
              for action in ("walking", "eating", "phoning", "sitting")]
    windows = np.stack([m[i:i + 50] for m in motion for i in range(0, 400, 50)]).astype(np.float32)
    repairer = Repairer.from_pretrained("h36m22")
    assert repairer.config.window == 50 and "body-frame" not in repairer.active_steps()  # the 22 joints lack the hips
    # Measured: random-joints-0.4 3.15 mm against 7.23 for linear interpolation, leg-arm 3.07 against 7.36.
    for pattern, ratio in (("random-joints-0.4", 0.6), ("leg-arm", 0.6)):
        holes, mask = corrupt_windows(windows, pattern, "h36m22", seed=0)
        linear = joint_errors(LinearInterpolation().repair(holes, mask).positions, windows)[~mask].mean()
        repaired = joint_errors(repairer.repair(holes, mask, seed=0).positions, windows)[~mask].mean()
        assert repaired < ratio * linear, (pattern, repaired, linear)
