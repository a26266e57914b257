"""Long sequences are repaired in segments (bounded working memory) as well as whole."""

import numpy as np
import pytest

import posefix.models.repairer as repairer_module
from posefix.io.dataset import find_data_root, load_split
from posefix.metrics import joint_errors
from posefix.models import Repairer


@pytest.fixture(scope="module")
def long_motion():
    recordings = [seq.positions for _, seq in load_split(find_data_root(None), "test", fps=25.0, skeleton="cmu25")]
    return np.concatenate(recordings)[:1500]


def test_segments_repair_as_well_as_the_whole_sequence(long_motion, monkeypatch):
    repairer = Repairer.from_pretrained("cmu25")
    mask = np.random.default_rng(0).random(long_motion.shape[:2]) > 0.2
    mask[590:640, 10:14] = False  # a block across the cut at frame 600
    mask[880:1260] = False  # frames missing whole, longer than a segment
    holes = np.where(mask[..., None], long_motion, np.nan).astype(np.float32)
    whole = repairer.repair(holes, seed=0, samples=2)
    monkeypatch.setattr(repairer_module, "SEGMENT_FRAMES", 300)
    monkeypatch.setattr(repairer_module, "MAX_GAP_REACH", 1200)
    segmented = repairer.repair(holes, seed=0, samples=2)
    assert segmented.samples.shape == (2,) + long_motion.shape and segmented.uncertainty.shape == mask.shape
    assert np.isfinite(segmented.positions).all()
    np.testing.assert_array_equal(segmented.positions[mask], long_motion[mask].astype(np.float32))
    errors = {name: joint_errors(r.positions, long_motion)[~mask].mean() for name, r in (("whole", whole), ("segments", segmented))}
    assert errors["segments"] == pytest.approx(errors["whole"], rel=0.03)
    block = (slice(590, 640), slice(10, 14))
    assert joint_errors(segmented.positions[block], long_motion[block]).mean() == pytest.approx(
        joint_errors(whole.positions[block], long_motion[block]).mean(), rel=0.1)
    np.testing.assert_array_equal(repairer.repair(holes, seed=0, samples=2).positions, segmented.positions)  # seeded
