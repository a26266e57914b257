"""The built wheel installs into a fresh virtual environment and works there."""

import os
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(out), str(REPO)],
                   check=True, capture_output=True)
    return next(out.glob("posefix-*.whl"))


def test_wheel_ships_adapters_pretrained_and_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "posefix/adapters/__init__.py" in names
    assert "posefix/pretrained/cmu25-repairer/model.safetensors" in names
    assert "posefix/pretrained/cmu25-repairer/config.json" in names
    assert "posefix/skeletons/cmu38.json" in names and "posefix/data/cmu25_walking.npz" in names
    assert not any(name.startswith(("adapters/", "pretrained/", "tests/")) for name in names)


def test_wheel_installs_and_runs_in_a_clean_venv(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    # torch==2.13.0 is the CPU build on this machine's disk; the rest comes from the package index.
    install = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "torch==2.13.0", str(wheel)],
                             capture_output=True, text=True)
    assert install.returncode == 0, install.stderr[-2000:]
    code = ("import posefix; from posefix.adapters import ZeroVelocity; from posefix import Repairer; "
            "print(ZeroVelocity().name, Repairer.from_pretrained('cmu25').skeleton, posefix.__file__)")
    run = subprocess.run([str(python), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("zero-velocity cmu25") and str(env_dir) in run.stdout
    cli = subprocess.run([str(env_dir / "bin" / "posefix"), "--help"], capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "COLUMNS": "120"})
    assert cli.returncode == 0 and "repair" in cli.stdout
