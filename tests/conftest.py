import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

if "PYTEST_XDIST_WORKER" in os.environ:
    # One test process a core: one torch thread each, so processes do not fight over the cores.
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import pytest

from posefix.io.dataset import find_data_root

REPO = Path(__file__).resolve().parents[1]
PACKED_H36M = REPO.parent / "shared" / "data" / "h36m"


def unpack_h36m(dest: Path, *subjects: str) -> Path:
    """The packed Human3.6M subjects unpacked into ``dest`` (the test is skipped where the packed copy is absent)."""
    missing = [s for s in subjects if not (PACKED_H36M / f"{s}.tar.xz").is_file()]
    if missing:
        pytest.skip(f"no packed Human3.6M {', '.join(missing)} at {PACKED_H36M}")
    subprocess.run(["bash", str(PACKED_H36M / "unpack.sh"), str(dest), *subjects], check=True, capture_output=True)
    return dest


def run_posefix(capsys, *args) -> tuple[int, str, str]:
    """The posefix command in-process, as a user runs it: (exit status, stdout, stderr)."""
    with mock.patch.object(sys, "argv", ["posefix", *map(str, args)]):
        from posefix.cli import main

        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="session")
def data_root() -> Path:
    """The shared CMU-Mocap folder (../shared/data/cmu_mocap beside the repository)."""
    os.chdir(REPO)
    return find_data_root()


@pytest.fixture(scope="session")
def walking():
    from posefix.demo import sample_path
    from posefix.io import load

    return load(sample_path())


@pytest.fixture
def rng():
    return np.random.default_rng(0)
