import numpy as np
import pytest

from posefix import skeletons
from posefix.errors import PosefixInputError
from posefix.io import load, read_expmap, resample, save
from posefix.io.expmap import read_rows
from posefix.io.fk import protocol_fk
from posefix.sequence import Sequence


@pytest.mark.parametrize("name", ["test/walking/walking_1.txt", "test/jumping/jumping_1.txt", "train/basketball/basketball_2.txt"])
def test_cmu_bone_lengths_are_constant(data_root, name):
    rows = read_rows(data_root / name)[1:]
    full = skeletons.get("cmu38")
    positions = protocol_fk(rows[:, np.asarray(full.expmap_columns)], full)
    lengths = np.stack([np.linalg.norm(positions[:, c] - positions[:, p], axis=-1) for p, c in full.bones()], axis=1)
    assert np.abs(lengths - lengths[0]).max() < 1e-4
    assert lengths[0].max() > 400  # femur and tibia in mm


def test_cmu_reader_drops_rest_row_and_resamples_to_25fps(data_root):
    path = data_root / "test/walking/walking_1.txt"
    frames_120 = len(read_rows(path)) - 1
    seq = read_expmap(path, fps=25)
    assert seq.skeleton == "cmu25" and seq.fps == 25
    assert seq.num_frames == int((frames_120 - 1) / 120 * 25) + 1
    full = read_expmap(path, fps=120, skeleton="cmu38")
    assert full.num_frames == frames_120
    # Frame k at 25 fps is time k/25 s, i.e. 120 Hz frame 4.8k.
    expected = 0.2 * full.positions[4, list(skeletons.get("cmu25").full_indices)] + 0.8 * full.positions[5, list(skeletons.get("cmu25").full_indices)]
    np.testing.assert_allclose(seq.positions[1], expected, atol=1e-3)


def _h36m_row(angles: dict[int, tuple[float, float, float]]) -> list[float]:
    row = [0.0] * 99
    row[0:3] = [5.0, -3.0, 12.0]  # root displacement: dropped by the protocol
    row[3:6] = [0.3, 0.2, 0.1]  # root rotation: dropped too
    for joint, value in angles.items():
        row[3 + 3 * joint:6 + 3 * joint] = value
    return row


def test_h36m_file_written_here_reads_back_to_expected_positions(tmp_path):
    # Frame 0: rest pose. Frame 1: the right knee (joint 2, "RightLeg") bent 90 degrees about x.
    rows = [_h36m_row({}), _h36m_row({2: (np.pi / 2, 0.0, 0.0)})]
    path = tmp_path / "S5_walking_1.txt"
    path.write_text("\n".join(",".join(f"{v:.8f}" for v in row) for row in rows) + "\n")
    seq = read_expmap(path, fps=50, skeleton="h36m32")
    full = skeletons.get("h36m32")
    rest = np.zeros((32, 3))
    for j, p in enumerate(full.parents):
        rest[j] = full.offsets_mm[j] + (rest[p] if p > 0 else 0)
    np.testing.assert_allclose(seq.positions[0], rest, atol=1e-3)
    # Row-vector convention: the shin offset (0, -454.2, 0) @ R_x(90deg) = (0, 0, +454.2).
    shin = seq.positions[1, 3] - seq.positions[1, 2]
    np.testing.assert_allclose(shin, [0.0, 0.0, 454.206447], atol=1e-3)
    np.testing.assert_allclose(seq.positions[1, :3], rest[:3], atol=1e-3)
    sub = read_expmap(path, fps=50)
    assert sub.skeleton == "h36m22" and sub.positions.shape == (2, 22, 3)


def test_text_file_errors(tmp_path):
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    with pytest.raises(PosefixInputError, match="empty"):
        read_expmap(empty)
    truncated = tmp_path / "truncated.txt"
    truncated.write_text(",".join(["0"] * 117) + "\n" + ",".join(["0"] * 50) + "\n")
    with pytest.raises(PosefixInputError, match="line 2 has 50 values"):
        read_expmap(truncated)
    wrong = tmp_path / "wrong.txt"
    wrong.write_text(",".join(["0"] * 40) + "\n")
    with pytest.raises(PosefixInputError, match="117.*99"):
        read_expmap(wrong)
    with pytest.raises(PosefixInputError, match="not a subset of cmu38"):
        read_expmap(_cmu_file(tmp_path), skeleton="h36m22")


def _cmu_file(tmp_path):
    path = tmp_path / "cmu.txt"
    path.write_text("\n".join(",".join(["0.1"] * 117) for _ in range(5)))
    return path


def test_npz_round_trip_keeps_missing_joints_and_unknown_keys(tmp_path, walking):
    mask = np.ones(walking.positions.shape[:2], bool)
    mask[3, 4] = False
    seq = walking.with_positions(walking.positions, mask)
    seq.extras["subject"] = np.str_("S5")
    seq.extras["camera"] = np.arange(4)
    path = save(tmp_path / "a.npz", seq)
    back = load(path)
    assert np.isnan(back.positions[3, 4]).all() and not back.mask[3, 4]
    np.testing.assert_array_equal(back.positions[~np.isnan(back.positions)], seq.positions[~np.isnan(seq.positions)])
    assert str(back.extras["subject"]) == "S5" and back.extras["camera"].tolist() == [0, 1, 2, 3]
    assert back.fps == 25 and back.skeleton == "cmu25"


def test_npz_errors_and_input_protection(tmp_path, walking):
    path = save(tmp_path / "in.npz", walking)
    before = path.read_bytes()
    with pytest.raises(PosefixInputError, match="output path is the input"):
        save(path, walking, source=path)
    assert path.read_bytes() == before
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(PosefixInputError, match="empty"):
        load(tmp_path / "empty.npz")
    (tmp_path / "cut.npz").write_bytes(before[: len(before) // 2])
    with pytest.raises(PosefixInputError, match="not an .npz|truncated"):
        load(tmp_path / "cut.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(PosefixInputError, match="not an .npz"):
        load(tmp_path / "text.npz")
    np.savez(tmp_path / "noskel.npz", positions=walking.positions)
    with pytest.raises(PosefixInputError, match="skeleton and fps"):
        load(tmp_path / "noskel.npz")
    assert load(tmp_path / "noskel.npz", skeleton="cmu25", fps=25).num_frames == walking.num_frames
    assert not list(tmp_path.glob(".*.tmp*")), "no temporary files are left behind"


def test_sequence_validation(walking):
    with pytest.raises(PosefixInputError, match="25 joints but skeleton 'h36m22' has 22"):
        Sequence(positions=walking.positions, fps=25, skeleton="h36m22")
    with pytest.raises(PosefixInputError, match="look like metres.*multiply by 1000"):
        Sequence(positions=walking.positions / 1000, fps=25, skeleton="cmu25")
    with pytest.raises(PosefixInputError, match="shape \\(frames, joints, 3\\)"):
        Sequence(positions=walking.positions.reshape(75, -1), fps=25, skeleton="cmu25")
    bad = walking.positions.copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(PosefixInputError, match="Inf"):
        Sequence(positions=bad, fps=25, skeleton="cmu25")
    with pytest.raises(PosefixInputError, match="mask must have shape"):
        Sequence(positions=walking.positions, mask=np.ones((75, 24), bool), fps=25, skeleton="cmu25")
    with pytest.raises(PosefixInputError, match="positive"):
        Sequence(positions=walking.positions, fps=0, skeleton="cmu25")


def test_resample_is_linear_in_time_and_respects_the_mask():
    t = np.arange(121, dtype=np.float32)  # 1 s at 120 Hz
    positions = np.stack([t, 2 * t, -t], axis=-1)[:, None, :].repeat(2, axis=1)
    out, _ = resample(positions, 120, 25)
    assert len(out) == 26
    np.testing.assert_allclose(out[:, 0, 0], np.arange(26) * 120 / 25, atol=1e-4)
    mask = np.ones((121, 2), bool)
    mask[10, 1] = False
    positions[10, 1] = np.nan
    out, new_mask = resample(positions, 120, 25, mask=mask)
    assert not new_mask[2, 1] and new_mask[2, 0] and np.isnan(out[2, 1]).all()
    assert np.isfinite(out[new_mask]).all()
