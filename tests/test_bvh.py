"""BVH in and out (posefix.io.bvh): a CMU trial in the common conversion's layout reads onto cmu38 / cmu25 exactly as
the exp-map reader reads the same motion, exported positions read back as they were, bad files get clear errors."""

import numpy as np
import pytest
from conftest import run_posefix, unpack_h36m
from scipy.spatial.transform import Rotation

from posefix import load, skeletons
from posefix.io import save
from posefix.io.bvh import CMU_BVH_JOINTS, UNITS_MM, cmu_positions, is_cmu, read_bvh, write_bvh
from posefix.io.expmap import read_expmap, read_rows


def cmu_bvh_text(rows: np.ndarray) -> str:
    """CMU exp-map rows (117 columns) written as the CMU BVH conversion lays them out: 31 joints with the ASF's
    bone offsets in its unit, ZXY channels, end sites, 120 Hz."""
    full = skeletons.get("cmu38")
    expmaps = rows[:, np.asarray(full.expmap_columns)]
    offsets = np.asarray(full.offsets_mm) / UNITS_MM["asf"]
    lines = ["HIERARCHY"]

    def write(j: int, depth: int) -> None:
        pad, offset = "  " * depth, " ".join(f"{v:.6f}" for v in offsets[j])
        if CMU_BVH_JOINTS[j] is None:
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {offset}", f"{pad}}}"])
            return
        channels = "6 Xposition Yposition Zposition" if j == 0 else "3"
        lines.extend([f"{pad}{'ROOT' if j == 0 else 'JOINT'} {CMU_BVH_JOINTS[j]}", f"{pad}{{", f"{pad}  OFFSET {offset}",
                      f"{pad}  CHANNELS {channels} Zrotation Xrotation Yrotation"])
        for child in (c for c, p in enumerate(full.parents) if p == j):
            write(child, depth + 1)
        lines.append(f"{pad}}}")

    write(0, 0)
    joints = [j for j, name in enumerate(CMU_BVH_JOINTS) if name is not None]
    # The exp-map rows rotate row vectors (posefix.io.fk); a BVH channel rotates column vectors: the inverse.
    euler = Rotation.from_rotvec(-expmaps[:, joints].reshape(-1, 3)).as_euler("ZXY", degrees=True)
    euler = euler.reshape(len(rows), -1)
    lines += ["MOTION", f"Frames: {len(rows)}", "Frame Time: 0.008333"]
    lines += [" ".join(f"{v:.6f}" for v in np.concatenate([row[:3] * 10.0, angles])) for row, angles in zip(rows, euler)]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def trial(tmp_path_factory, data_root):
    source = data_root / "test" / "walking" / "walking_1.txt"
    path = tmp_path_factory.mktemp("bvh") / "walking.bvh"
    path.write_text(cmu_bvh_text(read_rows(source)[1:241]))  # 2 s; row 0 of a CMU file is a rest row
    return source, path


def test_a_cmu_bvh_reads_as_the_exp_map_reader_reads_the_same_motion(trial):
    source, path = trial
    motion = read_bvh(path)
    assert is_cmu(motion) and motion.fps == 120.0 and len(motion.joint_names) == 38
    positions, root = cmu_positions(motion, UNITS_MM["asf"])
    expected = read_expmap(source, fps=120.0, skeleton="cmu38").positions[:240]
    np.testing.assert_allclose(positions, expected, atol=1e-2)
    assert np.ptp(root[:, 0]) > 100.0  # the walk moves: its trajectory is kept beside the positions


def test_posefix_convert_reads_a_cmu_bvh_at_the_models_rate(trial, tmp_path, capsys):
    source, path = trial
    code, out, err = run_posefix(capsys, "convert", path, "-o", tmp_path / "walk.npz")
    assert code == 0, err
    assert "units: asf assumed" in err and "120 Hz" in out
    sequence = load(tmp_path / "walk.npz")
    assert sequence.skeleton == "cmu25" and sequence.fps == 25.0 and sequence.num_frames == 50
    expected = read_expmap(source, fps=25.0, skeleton="cmu25").positions[:50]
    np.testing.assert_allclose(sequence.positions, expected, atol=0.05)


def test_repaired_motion_exported_as_bvh_reads_back_where_it_was_in_the_world(trial, tmp_path, capsys):
    _, path = trial
    assert run_posefix(capsys, "convert", path, "--fps", "120", "-o", tmp_path / "walk.npz")[0] == 0
    code, out, err = run_posefix(capsys, "convert", tmp_path / "walk.npz", "-o", tmp_path / "walk.bvh")
    assert code == 0, err
    written, original = read_bvh(tmp_path / "walk.bvh"), read_bvh(path)
    names = skeletons.get("cmu25").joint_names
    ours = written.positions[:, [written.joint_names.index(n) for n in names]]
    cmu = [CMU_BVH_JOINTS[i] or f"{CMU_BVH_JOINTS[i - 1]}_end" for i in skeletons.get("cmu25").full_indices]
    theirs = original.positions[:, [original.joint_names.index(n) for n in cmu]] * UNITS_MM["asf"]
    np.testing.assert_allclose(ours, theirs, atol=0.05)  # mm: the root's turn and path are put back


@pytest.fixture(scope="module")
def h36m_walk(tmp_path_factory):
    root = unpack_h36m(tmp_path_factory.mktemp("h36m"), "S11")
    return read_expmap(root / "S11" / "walking_1.txt", fps=25.0, skeleton="h36m17").positions[:40]


@pytest.mark.parametrize("skeleton", ["h36m17", "cmu25"])
def test_exported_positions_read_back_as_they_were(walking, h36m_walk, tmp_path, skeleton):
    positions = h36m_walk if skeleton == "h36m17" else walking.positions[:40]
    write_bvh(tmp_path / "out.bvh", positions, skeleton, 25.0)
    motion = read_bvh(tmp_path / "out.bvh")
    assert motion.fps == 25.0
    back = motion.positions[:, [motion.joint_names.index(n) for n in skeletons.get(skeleton).joint_names]]
    # A bone under a joint with one child keeps its median length, so only a length that changes moves a joint
    # (at most 2.5 mm measured on the cmu25 walk).
    error = np.linalg.norm(back - positions, axis=-1)
    assert error.mean() < 0.05 and error.max() < 3.0


def test_bad_bvh_input_gets_a_clear_error_and_writes_nothing(trial, tmp_path, capsys):
    _, path = trial
    text = path.read_text()
    header = text[: text.index("Frames:")]
    out = tmp_path / "out.npz"
    files = {"truncated.bvh": (text[: text.index("MOTION")], "not a readable BVH file"),
             "nan.bvh": (header + "Frames: 1\nFrame Time: 0.008333\n" + " ".join(["nan"] * 96) + "\n", "NaN"),
             "no-time.bvh": (header + "Frames: 1\nFrame Time: 0\n" + " ".join(["0"] * 96) + "\n", "Frame Time")}
    for name, (content, reason) in files.items():
        (tmp_path / name).write_text(content)
        code, _, err = run_posefix(capsys, "convert", tmp_path / name, "-o", out)
        assert code != 0 and reason in err and not out.exists(), (name, err)
    other = tmp_path / "other.bvh"
    write_bvh(other, np.arange(17 * 3, dtype=float).reshape(1, 17, 3).repeat(3, axis=0), "h36m17", 25.0)
    code, _, err = run_posefix(capsys, "convert", other, "--skeleton", "cmu25", "-o", out)
    assert code != 0 and "not the CMU conversion's" in err and not out.exists()
    # Export needs every joint: a sequence with one missing joint is refused and nothing is written.
    assert run_posefix(capsys, "convert", path, "-o", tmp_path / "walk.npz")[0] == 0
    sequence = load(tmp_path / "walk.npz")
    mask = sequence.mask.copy()
    mask[3, 4] = False
    save(tmp_path / "holes.npz", sequence.with_positions(sequence.positions, mask))
    code, _, err = run_posefix(capsys, "convert", tmp_path / "holes.npz", "-o", tmp_path / "holes.bvh")
    assert code != 0 and "repair it first" in err and not (tmp_path / "holes.bvh").exists()
