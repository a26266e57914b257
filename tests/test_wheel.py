"""The built wheel installs into a fresh virtual environment and works there."""

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
from packaging.requirements import Requirement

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
    metadata = Parser().parsestr(zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode())
    required = {Requirement(line).name for line in metadata.get_all("Requires-Dist") if "extra ==" not in line}
    assert {"torch", "numpy", "pydantic", "typer", "safetensors", "scipy", "matplotlib"} <= required


def test_wheel_installs_and_runs_in_a_clean_venv(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    # The dependencies (torch is hundreds of MB) come from this environment through a path entry,
    # which does not run its .pth files, so the editable checkout stays invisible; only the wheel installs.
    site_dir = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                              capture_output=True, text=True, check=True).stdout.strip()
    Path(site_dir, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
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
