"""Repairing many files: one output per input, resumable, failures listed, and sharded under torchrun."""

import os
import shutil
from dataclasses import dataclass
import subprocess
import sys

import numpy as np
import pytest

from posefix.batch import find_inputs, output_for
from conftest import run_posefix
from posefix.corrupt import corrupt
from posefix.io import load, save
from posefix.sequence import Sequence
from posefix.io.dataset import load_split


@pytest.fixture(scope="module")
def recordings(data_root, tmp_path_factory):
    """Six occluded CMU test windows as files (four of 60 frames, one of 40 in a subfolder, one of 60 at 30 fps
    read as 25) and one truncated file."""
    root = tmp_path_factory.mktemp("many")
    walk, run = sorted((seq for _, seq in load_split(data_root, "test")), key=lambda s: -s.num_frames)[:2]
    clips = [walk.positions[i * 60:(i + 1) * 60] for i in range(3)] + [run.positions[:60]]
    rng = np.random.default_rng(0)
    for i, clip in enumerate(clips):
        c = corrupt(clip, "random-joints-0.3", rng, "cmu25")
        save(root / f"clip{i}.npz", Sequence(positions=c.positions, mask=c.mask, fps=25.0, skeleton="cmu25"))
    c = corrupt(run.positions[100:140], "leg-arm", rng, "cmu25")
    (root / "more").mkdir()
    save(root / "more" / "short.npz", Sequence(positions=c.positions, mask=c.mask, fps=25.0, skeleton="cmu25"))
    (root / "broken.npz").write_bytes((root / "clip0.npz").read_bytes()[:100])
    return root


@dataclass
class Run:
    exit_code: int
    output: str


@pytest.fixture
def run_cli(capsys):
    def run(*args) -> Run:
        code, out, err = run_posefix(capsys, *args)
        return Run(code, out + err)

    return run


def test_a_folder_is_repaired_file_by_file_and_a_rerun_skips_what_is_done(recordings, tmp_path, run_cli):
    out = tmp_path / "out"
    result = run_cli("repair", recordings, "-o", out, "--seed", "0")
    assert result.exit_code == 2  # one input is broken
    assert "repaired 5 file(s)" in result.output and "1 failed" in result.output
    assert "broken.npz" in result.output
    for name in ("clip0", "clip1", "clip2", "clip3", "more/short"):
        repaired, source = load(out / f"{name}.repaired.npz"), load(recordings / f"{name}.npz")
        assert np.isfinite(repaired.positions).all()
        np.testing.assert_array_equal(repaired.positions[source.mask], source.positions[source.mask])
        np.testing.assert_array_equal(repaired.extras["observed_mask"], source.mask)
    (out / "clip2.repaired.npz").unlink()  # as if the run had stopped there
    again = run_cli("repair", recordings, "-o", out, "--seed", "0")
    assert "repaired 1 file(s)" in again.output and "skipped 4 already there" in again.output
    assert (out / "clip2.repaired.npz").is_file()


def test_batched_files_match_the_same_files_repaired_alone(recordings, tmp_path, run_cli):
    files = [recordings / f"clip{i}.npz" for i in range(4)]
    result = run_cli("repair", *files, "-o", tmp_path / "batched", "--method", "linear")
    assert result.exit_code == 0, result.output
    for file in files[:2]:
        alone = tmp_path / f"{file.stem}.alone.npz"
        assert run_cli("repair", file, "-o", alone, "--method", "linear").exit_code == 0
        batched = load(tmp_path / "batched" / f"{file.stem}.repaired.npz")
        np.testing.assert_array_equal(load(alone).positions, batched.positions)
        np.testing.assert_array_equal(load(alone).extras["outliers"], batched.extras["outliers"])


def test_inputs_and_outputs_are_named_clearly(recordings, tmp_path, run_cli):
    inputs = find_inputs([recordings / "clip*.npz"])
    assert [relative.name for _, relative in inputs] == ["clip0.npz", "clip1.npz", "clip2.npz", "clip3.npz"]
    assert output_for(inputs[0][1], tmp_path) == tmp_path / "clip0.repaired.npz"
    result = run_cli("repair", recordings / "clip0.npz", recordings / "clip1.npz")
    assert result.exit_code == 2 and "need -o OUTDIR" in result.output
    result = run_cli("repair", tmp_path / "nothing*.npz", "-o", tmp_path / "out")
    assert result.exit_code == 2 and "no file matches" in result.output
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shutil.copy(recordings / "clip0.npz", tmp_path / "a")
    shutil.copy(recordings / "clip0.npz", tmp_path / "b")
    result = run_cli("repair", tmp_path / "a" / "clip0.npz", tmp_path / "b" / "clip0.npz", "-o", tmp_path / "out")
    assert result.exit_code == 2 and "same output" in result.output


def test_torchrun_shards_the_files_across_processes(recordings, tmp_path):
    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    if torchrun is None:
        pytest.skip("torchrun is not installed beside this python")
    files = [str(recordings / f"clip{i}.npz") for i in range(4)] + [str(recordings / "more")]
    result = subprocess.run([torchrun, "--standalone", "--nproc-per-node", "2", "-m", "posefix.cli", "repair", *files,
                             "-o", str(tmp_path / "out"), "--method", "linear"], capture_output=True, text=True,
                            timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "(process 1 of 2)" in result.stdout and "(process 2 of 2)" in result.stdout
    written = sorted(p.name for p in (tmp_path / "out").rglob("*.npz"))
    assert written == sorted(["clip0.repaired.npz", "clip1.repaired.npz", "clip2.repaired.npz", "clip3.repaired.npz",
                              "short.repaired.npz"])
