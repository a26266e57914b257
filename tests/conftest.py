import os
from pathlib import Path

import numpy as np
import pytest

from posefix.io.dataset import find_data_root

REPO = Path(__file__).resolve().parents[1]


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
