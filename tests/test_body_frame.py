"""Poses from any camera are repaired alike: the pelvis frame of models trained in it (posefix.body_frame)."""

import numpy as np
import pytest
from conftest import unpack_h36m
from scipy.spatial.transform import Rotation

from posefix.body_frame import frame_joints, from_pelvis_frame, pelvis_rotations, to_pelvis_frame
from posefix.diffusion import NetworkConfig
from posefix.io.expmap import read_expmap
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    root = unpack_h36m(tmp_path_factory.mktemp("h36m"), "S11")
    return read_expmap(root / "S11" / "walking_1.txt", fps=25.0, skeleton="h36m17", format="h36m").positions[:80]


@pytest.fixture(scope="module")
def repairer(walk):
    """A small h36m17 Repairer with random weights: what is checked holds for any weights."""
    config = RepairerConfig(skeleton="h36m17", window=25, default_steps=1, trained_from_step=49,
                            network=NetworkConfig(frames=25, joints=17, width=32, depth=2),
                            normalisation=Normalisation(mean_pose=walk.mean(axis=0).tolist(), position_scale=300.0,
                                                        residual_scale_by_span=[1.0, 10.0, 20.0, 30.0]))
    return Repairer(config)


def _turn(positions, rotation):
    return (positions @ rotation.as_matrix().T.astype(np.float32)).astype(np.float32)


def test_the_pelvis_frame_of_real_motion_turned_by_a_camera_is_found(walk):
    joints = frame_joints("h36m17")
    camera = Rotation.from_euler("xyz", [95, -30, 160], degrees=True)
    seen = _turn(walk, camera)[None]
    mask = np.ones(seen.shape[:3], bool)
    mask[0, 10:20, joints[1:]] = False  # frames that show none of the frame's joints take interpolated rotations
    rotations = pelvis_rotations(seen, mask, walk.mean(axis=0), joints)
    back = to_pelvis_frame(seen, rotations)
    # Hips back where the pelvis frame has them, within the spine's bend (a few degrees).
    assert np.linalg.norm(back[0][:, joints[1:3]] - walk[:, joints[1:3]], axis=-1).max() < 25.0
    np.testing.assert_allclose(from_pelvis_frame(back, rotations), seen, atol=1e-3)
    assert pelvis_rotations(seen, np.zeros_like(mask), walk.mean(axis=0), joints) is None
    assert frame_joints("h36m22") is None  # the 22 joints lack the hips


def test_the_same_motion_from_any_camera_is_repaired_the_same_way(repairer, walk):
    mask = np.random.default_rng(0).random(walk.shape[:2]) > 0.3
    one, other = Rotation.from_euler("xyz", [100, 30, -60], degrees=True), Rotation.from_euler("zyx", [-20, 170, 45], degrees=True)
    results = []
    for camera in (one, other):
        seen = np.where(mask[..., None], _turn(walk, camera), np.nan)
        out = repairer.repair(seen, seed=0, samples=2)
        np.testing.assert_array_equal(out.positions[mask], _turn(walk, camera)[mask])  # observations kept exactly
        results.append(_turn(out.positions, camera.inv()))
    np.testing.assert_allclose(results[0], results[1], atol=1e-2)
    # Without the pelvis frame the model sees each camera's view as it comes, and the repairs disagree.
    plain = [_turn(repairer.repair(np.where(mask[..., None], _turn(walk, c), np.nan), seed=0, samples=2,
                                   body_frame=False).positions, c.inv()) for c in (one, other)]
    assert np.abs(plain[0] - plain[1]).max() > 1.0


def test_motion_already_in_the_pelvis_frame_is_left_as_it_is(repairer, walk):
    holes = walk.copy()
    holes[20:30, 12:14] = np.nan
    np.testing.assert_array_equal(repairer.repair(holes, seed=0).positions,
                                  repairer.repair(holes, seed=0, body_frame=False).positions)
    assert repairer.active_steps()[0] == "body-frame" and "body-frame" not in repairer.without("body-frame").active_steps()


def _angles_deg(rotations, truth):
    return np.degrees((Rotation.from_matrix(rotations.reshape(-1, 3, 3)) * truth.inv()).magnitude())


def test_a_noisy_sequence_has_its_pelvis_frame_fitted_to_a_window_of_frames(walk):
    joints = frame_joints("h36m17")
    camera = Rotation.from_euler("xyz", [-70, 20, 110], degrees=True)
    rng = np.random.default_rng(3)
    noisy = _turn(walk + rng.normal(0.0, 30.0, walk.shape).astype(np.float32), camera)[None]
    mask = np.ones(noisy.shape[:3], bool)
    per_frame = _angles_deg(pelvis_rotations(noisy, mask, walk.mean(axis=0), joints), camera)
    pooled = _angles_deg(pelvis_rotations(noisy, mask, walk.mean(axis=0), joints, pool=np.array([25])), camera)
    # The hips lie 130 mm from the root: 30 mm of noise turns a frame's own fit by about ten degrees.
    assert np.median(per_frame) > 3 * np.median(pooled) and pooled.max() < 8.0
    # A window as long as the sequence gives one rotation for all of its frames.
    whole = pelvis_rotations(noisy, mask, walk.mean(axis=0), joints, pool=np.array([len(walk)]))[0]
    np.testing.assert_allclose(whole, np.broadcast_to(whole[0], whole.shape), atol=1e-6)


def test_an_exact_sequence_keeps_a_steady_up_axis_and_each_frames_x_axis_on_its_hips(walk):
    joints = frame_joints("h36m17")
    # The subject turns about the pelvis's up axis (y) by 90 degrees over the sequence, seen from a tilted camera.
    camera = Rotation.from_euler("xyz", [80, -25, 140], degrees=True)
    turning = Rotation.from_euler("y", np.linspace(0, 90, len(walk))[:, None], degrees=True)
    truth = camera * turning
    seen = np.einsum("tij,tkj->tki", truth.as_matrix(), walk).astype(np.float32)[None]
    mask = np.ones(seen.shape[:3], bool)
    mask[0, ::3, joints[3]] = False  # the spine unseen in every third frame
    per_frame = pelvis_rotations(seen, mask, walk.mean(axis=0), joints)[0]
    steady = pelvis_rotations(seen, mask, walk.mean(axis=0), joints, steady=np.array([25]))[0]
    # The spine bends as the subject walks: frames fitted to it wobble; the steady frame follows the turn.
    assert np.median(_angles_deg(per_frame, truth)) > 2 * np.median(_angles_deg(steady, truth))
    assert _angles_deg(steady, truth).max() < 2.0
    hips = seen[0, :, joints[2]] - seen[0, :, joints[1]]
    np.testing.assert_allclose(steady[:, :, 0], hips / np.linalg.norm(hips, axis=-1, keepdims=True), atol=1e-5)
    np.testing.assert_allclose(np.einsum("tji,tjk->tik", steady, steady), np.broadcast_to(np.eye(3), steady.shape), atol=1e-5)
    assert np.allclose(np.linalg.det(steady), 1.0, atol=1e-5)


def test_the_steady_up_axis_repairs_exact_joints_seen_from_a_camera_closer_to_the_truth(tmp_path_factory):
    root = unpack_h36m(tmp_path_factory.mktemp("h36m-s11"), "S11")
    model = Repairer.from_pretrained("h36m17-repairer")
    motion = read_expmap(root / "S11" / "discussion_1.txt", fps=25.0, skeleton="h36m17", format="h36m").positions
    windows = np.stack([motion[s:s + 25] for s in range(0, 1000, 50)])
    cameras = Rotation.random(len(windows), random_state=1).as_matrix().astype(np.float32)
    seen = np.einsum("nij,ntkj->ntki", cameras, windows)
    mask = np.random.default_rng(0).random(seen.shape[:3]) > 0.2
    holes = np.where(mask[..., None], seen, np.nan)
    assert "steady-up" in model.active_steps() and "steady-up" not in model.without("steady-up").active_steps()

    def error(repairer):
        return np.linalg.norm(repairer.repair(holes, seed=0, samples=1).positions - seen, axis=-1)[~mask].mean()

    with_steady, without = error(model), error(model.without("steady-up"))
    in_pelvis_frame = np.linalg.norm(model.repair(np.where(mask[..., None], windows, np.nan), seed=0, samples=1).positions
                                     - windows, axis=-1)[~mask].mean()
    assert with_steady < 0.9 * without
    assert with_steady < 1.1 * in_pelvis_frame
