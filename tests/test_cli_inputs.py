"""Bad input through the command line, in-process: exit 2 with one line that says what is wrong, input intact."""

import errno
import json
import shutil
import zipfile
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from conftest import run_posefix
from posefix.io import load, save

ROOT = Path(__file__).resolve().parents[1]


def cli(capsys, *args):
    return run_posefix(capsys, *args)


@pytest.fixture
def files(tmp_path, walking):
    clean = save(tmp_path / "walk.npz", walking)
    occluded_positions = walking.positions.copy()
    occluded_positions[::3, 4] = np.nan
    occluded = save(tmp_path / "occ.npz", walking.with_positions(occluded_positions))
    arrays = dict(np.load(clean))
    no_rate = tmp_path / "no_rate.npz"
    np.savez(no_rate, **{k: v for k, v in arrays.items() if k != "fps"})
    string_rate = tmp_path / "string_rate.npz"
    np.savez(string_rate, **{**arrays, "fps": np.str_("25")})
    array_rate = tmp_path / "array_rate.npz"
    np.savez(array_rate, **{**arrays, "fps": np.array([25.0, 25.0])})
    zero_rate = tmp_path / "zero_rate.npz"
    np.savez(zero_rate, **{**arrays, "fps": np.float64(0.0)})
    nothing = tmp_path / "nothing.npz"
    np.savez(nothing, **{**arrays, "positions": np.full_like(arrays["positions"], np.nan), "mask": np.zeros_like(arrays["mask"])})
    objects = tmp_path / "objects.npz"
    np.savez(objects, positions=np.array([{"a": 1}], dtype=object))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(clean.read_bytes()[: clean.stat().st_size // 2])
    model = tmp_path / "bad-model"
    shutil.copytree(ROOT / "pretrained" / "cmu25-repairer", model)
    config = json.loads((model / "config.json").read_text())
    (model / "config.json").write_text(json.dumps({**config, "window": 0}))
    typo = tmp_path / "typo-model"
    shutil.copytree(ROOT / "pretrained" / "cmu25-repairer", typo)
    (typo / "config.json").write_text(json.dumps({**config, "defualt_steps": 3}))
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "folder.npz").mkdir()
    return {name: path for name, path in locals().items() if isinstance(path, Path)} | {"tmp": tmp_path}


BAD = [
    (("repair", "{occluded}", "-o", "{tmp}/folder.npz"), "is a folder"),
    (("repair", "{occluded}", "-o", "{tmp}/a_file/out.npz"), "is a file, not a folder"),
    (("convert", "{text}", "--fps", "nan"), "--fps must be a positive number"),
    (("convert", "{text}", "--fps", "inf"), "--fps must be a positive number"),
    (("repair", "{string_rate}"), "'fps' must be one number"),
    (("repair", "{array_rate}"), "'fps' must be one number"),
    (("repair", "{zero_rate}"), "fps must be a positive number"),
    (("repair", "{no_rate}"), "pass --fps"),
    (("corrupt", "{clean}", "--pattern", "leg-arm", "--seed", "-1"), "--seed"),
    (("corrupt", "{clean}", "--pattern", "leg-arm", "--seed", str(2**70)), "--seed"),
    (("repair", "{occluded}", "--seed", "-3"), "--seed"),
    (("plot", "{nothing}", "-o", "{tmp}/x.png"), "nothing to draw"),
    (("plot", "{clean}", "--panels", "0", "-o", "{tmp}/x.png"), "--panels"),
    (("repair", "{occluded}", "--model", "{model}"), "window"),
    (("repair", "{occluded}", "--model", "{typo}"), "defualt_steps"),
    (("repair", "{objects}"), "object arrays"),
    (("repair", "{truncated}"), "truncated or corrupted"),
    (("repair", "{occluded}", "--fps", "60"), "the file says 25 fps, but 60"),
    (("repair", "{occluded}", "--skeleton", "h36m22"), "the file says skeleton 'cmu25'"),
    (("repair", "{occluded}", "--skeleton", "kinect"), "unknown skeleton 'kinect'"),
    (("repair", "{occluded}", "--method", "linear", "--denoise"), "--denoise needs a stage"),
    (("repair", "{occluded}", "--steps", "0"), "steps must be at least 1"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[" ".join(a[:1] + a[2:4]) + f" [{i}]" for i, (a, _) in enumerate(BAD)])
def test_bad_input_exits_2_with_a_one_line_reason(capsys, files, data_root, args, message):
    names = {**{k: str(v) for k, v in files.items()}, "text": str(data_root / "test/walking/walking_1.txt")}
    before = {path: path.read_bytes() for path in files["tmp"].glob("*.npz") if path.is_file()}
    code, out, err = cli(capsys, *[a.format(**names) for a in args])
    assert code == 2, out + err
    assert message in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) <= 4, err
    assert {path: path.read_bytes() for path in before} == before


@pytest.mark.parametrize(("where", "error", "message"), [
    ("tempfile.mkstemp", OSError(errno.EROFS, "Read-only file system"), "cannot write in"),
    ("numpy.savez", OSError(errno.ENOSPC, "No space left on device"), "No space left on device); nothing was written"),
])
def test_an_unwritable_or_full_disk_is_a_clear_error_and_leaves_nothing(capsys, files, tmp_path, where, error, message):
    # Simulated: the tests may run as root, who can write into read-only folders.
    target = tmp_path / "out.npz"
    with mock.patch(where, side_effect=error):
        code, _, err = cli(capsys, "repair", files["occluded"], "--method", "linear", "-o", target)
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not target.exists() and not list(tmp_path.glob(".out.npz.*"))


def test_a_file_without_rate_or_skeleton_works_with_the_options(capsys, files, tmp_path):
    out_path = tmp_path / "repaired.npz"
    code, _, err = cli(capsys, "repair", files["no_rate"], "--method", "linear", "--fps", "25", "-o", out_path)
    assert code == 0, err
    assert load(out_path).fps == 25.0


def test_convert_refuses_a_rate_that_leaves_one_frame(capsys, data_root, tmp_path):
    out_path = tmp_path / "slow.npz"
    code, _, err = cli(capsys, "convert", data_root / "test/walking/walking_1.txt", "--fps", "0.2", "-o", out_path)
    assert code == 2 and "at least 2 are needed" in err and not out_path.exists()


def test_provenance_survives_repair_then_predict(capsys, files, tmp_path):
    repaired, forecast = tmp_path / "r.npz", tmp_path / "f.npz"
    assert cli(capsys, "repair", files["occluded"], "--method", "linear", "-o", repaired)[0] == 0
    assert cli(capsys, "predict", repaired, "--predictor", "zero-velocity", "--horizon", "5", "-o", forecast)[0] == 0
    truly_observed = load(files["occluded"]).mask
    np.testing.assert_array_equal(load(forecast).extras["observed_mask"], truly_observed)
    assert not load(forecast).extras["observed_mask"].all()
    with zipfile.ZipFile(forecast) as archive:
        assert "observed_mask.npy" in archive.namelist()
