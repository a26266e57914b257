"""The shipped Human3.6M models on the validation subject (S11, never trained on): the h36m17 Repairer as it comes and
from a camera, the h36m22 Repairer and forecaster."""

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


def test_the_shipped_h36m22_forecaster_beats_zero_and_constant_velocity_on_held_out_motion(tmp_path_factory):
    import torch

    from posefix.adapters import ConstantVelocity, ZeroVelocity
    from posefix.models.forecaster import MLPForecaster

    root = unpack_h36m(tmp_path_factory.mktemp("h36m22-forecast"), "S11")
    motion = [read_expmap(root / "S11" / f"{action}_1.txt", fps=25.0, skeleton="h36m22").positions
              for action in ("walking", "eating", "phoning", "sitting", "greeting", "directions")]
    windows = torch.from_numpy(np.stack([m[i:i + 75] for m in motion for i in range(0, min(len(m) - 75, 800), 40)]).astype(np.float32))
    past, future = windows[:, :50], windows[:, 50:]
    forecast = MLPForecaster.from_pretrained("h36m22").predict(past, 25)
    baselines = {"zero velocity": ZeroVelocity("h36m22").predict(past, 25),
                 "constant velocity": ConstantVelocity("h36m22").predict(past, 25)}

    def error(prediction, frame):  # mm, mean over windows and joints at one future frame (1-based)
        return float(torch.linalg.norm(prediction[:, frame - 1] - future[:, frame - 1], dim=-1).mean())

    ours = {frame: error(forecast, frame) for frame in (2, 10, 25)}  # 80, 400, 1000 ms
    # Measured: 10.48 / 52.26 / 94.60 mm (zero velocity 23.93 / 88.83 / 125.81, constant velocity 13.94 / 128.47 / 356.10).
    MEASURED = {2: 10.48, 10: 52.26, 25: 94.60}
    for frame, value in ours.items():
        for name, baseline in baselines.items():
            assert value < 0.9 * error(baseline, frame), (frame, name, value)
        assert value < 1.05 * MEASURED[frame], (frame, value, MEASURED[frame])
