"""3D pose estimator keypoints in: every reader on files written here in that format, with the units, axes and
layouts estimators use, and the bad-input rules."""

import json

import numpy as np
import pytest

from conftest import run_posefix, unpack_h36m
from posefix.io import load
from posefix.io.expmap import read_expmap
from posefix.io.keypoints import MEDIAPIPE_TO_H36M17, UP_AXES, backward_knees, read_keypoints, to_canonical
from posefix import skeletons



@pytest.fixture(scope="module")
def motion(tmp_path_factory):
    """Real Human3.6M motion on the 17 estimator joints, root-relative, y up, mm, 50 fps (S11 walking)."""
    root = unpack_h36m(tmp_path_factory.mktemp("h36m"), "S11")
    return read_expmap(root / "S11" / "walking_1.txt", fps=50.0, skeleton="h36m17").positions[:300].astype(np.float64)


def as_estimator(motion, *, metres=True, up="-y", jitter=0.0, seed=0):
    """What an estimator writes: a walking pelvis added, the given axes, metres, jitter."""
    rng = np.random.default_rng(seed)
    path = np.stack([np.linspace(0, 2000, len(motion)), np.zeros(len(motion)), np.full(len(motion), 4000.0)], axis=1)
    world = motion + path[:, None] + rng.normal(0, jitter, motion.shape)
    out = world @ UP_AXES[up]  # the inverse turn: canonical y-up -> the estimator's axes
    return out / 1000.0 if metres else out


def cli(capsys, *args):
    code, out, err = run_posefix(capsys, *args)
    return code, out + err


@pytest.mark.parametrize("up", ["-y", "z", "y"])
def test_metres_in_any_axes_come_back_as_the_motion(motion, up, tmp_path, capsys):
    np.save(tmp_path / "est.npy", as_estimator(motion, up=up))
    code, out = cli(capsys, "convert", tmp_path / "est.npy", "--fps", 50, "-o", tmp_path / "seq.npz")
    assert code == 0, out
    assert "units: m assumed" in out and {"-y": "y down", "z": "z up", "y": "y up"}[up] in out
    seq = load(tmp_path / "seq.npz")
    assert seq.skeleton == "h36m17" and seq.fps == 50.0 and seq.mask.all()
    np.testing.assert_allclose(seq.positions, motion - motion[:, :1], atol=0.05)  # root-relative, mm, y up
    np.testing.assert_allclose(seq.extras["root_mm"][:, 0], np.linspace(0, 2000, len(motion)), atol=0.05)


def test_confidences_nan_and_units_given(motion, tmp_path, capsys):
    keypoints = np.concatenate([as_estimator(motion, metres=False), np.ones(motion.shape[:2] + (1,))], axis=-1)
    keypoints[10:20, 13, 3] = 0.0  # the detector lost the left wrist
    keypoints[30, 5, :3] = np.nan
    keypoints[40:45, 2, 3] = 0.4
    np.savez(tmp_path / "est.npz", keypoints_3d=keypoints, fps=np.float64(50))
    code, out = cli(capsys, "convert", tmp_path / "est.npz", "--units", "mm", "--up", "-y", "-o", tmp_path / "seq.npz")
    assert code == 0, out
    assert "units:" not in out and "axes:" not in out  # nothing assumed
    seq = load(tmp_path / "seq.npz")
    assert not seq.mask[10:20, 13].any() and not seq.mask[30, 5] and seq.mask.sum() == motion.shape[0] * 17 - 11
    np.testing.assert_allclose(seq.confidence[40:45, 2], 0.4)


def test_output_never_overwrites_the_input(motion, tmp_path, capsys):
    np.savez(tmp_path / "est.npz", positions=as_estimator(motion))
    before = (tmp_path / "est.npz").read_bytes()
    code, out = cli(capsys, "convert", tmp_path / "est.npz", "--fps", 50)
    assert code == 2 and "input" in out
    assert (tmp_path / "est.npz").read_bytes() == before


def test_json_frames_and_normalised_units(motion, tmp_path, capsys):
    frames = [{"keypoints_3d": (pose / 3000.0).tolist(), "scores": [0.9] * 17} for pose in as_estimator(motion, metres=False)]
    (tmp_path / "est.json").write_text(json.dumps({"fps": 50, "frames": frames}))
    code, out = cli(capsys, "convert", tmp_path / "est.json")
    assert code == 0, out
    assert "normalised units" in out
    seq = load(tmp_path / "est.npz")
    legs = np.linalg.norm(seq.positions[:, 1] - seq.positions[:, 2], axis=-1)
    assert abs(np.median(legs) - np.median(np.linalg.norm(motion[:, 1] - motion[:, 2], axis=-1))) < 25  # scaled to people
    np.testing.assert_allclose(seq.confidence, 0.9, atol=1e-6)


def test_mediapipe_landmarks_map_onto_the_17_joints(motion, tmp_path):
    landmarks = np.zeros((len(motion), 33, 3))
    for joint, (_, _, sources) in MEDIAPIPE_TO_H36M17.items():
        if len(sources) == 1:
            landmarks[:, sources[0]] = motion[:, joint]
    landmarks[:, 23], landmarks[:, 24] = motion[:, 4], motion[:, 1]  # the hips
    landmarks[:, 7] = landmarks[:, 8] = motion[:, 10]  # ears at the head
    canonical = to_canonical(read_keypoints_from(landmarks / 1000, tmp_path), up="y")
    assert any("mediapipe33 mapped onto h36m17" in note for note in canonical.notes)
    for joint in (1, 2, 3, 5, 11, 13, 16):
        np.testing.assert_allclose(canonical.positions[:, joint] + canonical.root_mm,
                                   motion[:, joint] + 0, atol=0.05)


def read_keypoints_from(array, tmp_path):
    np.save(tmp_path / "landmarks.npy", array)
    return read_keypoints(tmp_path / "landmarks.npy")


def test_swapped_left_and_right_are_reported_and_fixed(motion, tmp_path, capsys):
    perm = skeletons.get("h36m17").mirror_permutation()
    assert backward_knees(motion) < 0.2
    np.save(tmp_path / "swapped.npy", as_estimator(motion)[:, perm])
    code, out = cli(capsys, "convert", tmp_path / "swapped.npy", "--fps", 50)
    assert code == 0 and "left and right look swapped" in out
    code, out = cli(capsys, "convert", tmp_path / "swapped.npy", "--fps", 50, "--swap-sides", "-o", tmp_path / "fixed.npz")
    assert code == 0 and "look swapped" not in out
    np.testing.assert_allclose(load(tmp_path / "fixed.npz").positions, motion - motion[:, :1], atol=0.05)


@pytest.mark.parametrize("write, message", [
    (lambda p: np.save(p / "k.npy", np.zeros((10, 20, 3))), "20 joints"),
    (lambda p: np.save(p / "k.npy", np.zeros((10, 17))), "shape (frames, joints, 3)"),
    (lambda p: np.save(p / "k.npy", np.full((10, 17, 3), np.nan)), "no joint is observed"),
    (lambda p: np.save(p / "k.npy", np.concatenate([np.ones((10, 17, 3)), np.full((10, 17, 1), 2.0)], -1)), "[0, 1]"),
    (lambda p: np.save(p / "k.npy", np.array([["a"] * 3] * 17 * 10).reshape(10, 17, 3)), "must be numbers"),
    (lambda p: (p / "k.npy").write_bytes(b"\x93NUMPY garbage"), "not a readable"),
    (lambda p: (p / "k.json").write_text("[[[1, 2, 3]], [[1, 2]]]"), "same number"),
    (lambda p: (p / "k.json").write_text('{"people": []}'), "'frames'"),
    (lambda p: np.savez(p / "k.npz", a=np.zeros(3), b=np.zeros(3)), "no keypoint array"),
])
def test_bad_keypoint_files_get_one_line(write, message, tmp_path, capsys):
    write(tmp_path)
    source = next(tmp_path.glob("k.*"))
    code, out = cli(capsys, "convert", source, "--fps", 25, "-o", tmp_path / "out.npz")
    assert code == 2 and message in out, out
    assert "Traceback" not in out and not (tmp_path / "out.npz").exists()


def test_a_rate_is_needed(motion, tmp_path, capsys):
    np.save(tmp_path / "est.npy", as_estimator(motion))
    code, out = cli(capsys, "convert", tmp_path / "est.npy")
    assert code == 2 and "--fps" in out
