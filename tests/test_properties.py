"""Property-based checks of the repair contract on real CMU motion (hypothesis; a fixed, bounded set of examples).

Any length from 2 to 2000 frames, any of the usual rates, random masks with long blocks (of any joints or of
whole limbs) and alternating frames, confidences and noise: the shipped Repairer either answers or refuses with the project's own input
error; its answer is finite, of the input's shape, keeps observed joints exactly, and on exact observations
is never more than 10% behind linear interpolation.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from posefix import skeletons
from posefix.baselines import LinearInterpolation
from posefix.errors import PosefixInputError
from posefix.io import read_expmap
from posefix.metrics import r_ade
from posefix.models import Repairer
from posefix.skeletons import LIMBS

RATES = [10, 24, 25, 30, 50, 60, 100, 120]
SOURCE = "train/directing_traffic/directing_traffic_4.txt"  # 31 s: 2000 frames even at 100 fps
EXAMPLES = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow],
                    database=None)


@pytest.fixture(scope="module")
def repairer():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture(scope="module")
def motion(data_root):
    return {fps: read_expmap(data_root / SOURCE, fps=fps, skeleton="cmu25").positions for fps in RATES}


@st.composite
def cases(draw):
    fps = draw(st.sampled_from(RATES))
    frames = draw(st.integers(2, 2000))
    offset = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["random", "block", "limbs", "alternating", "mixed"]))
    return fps, frames, offset, rng, kind, draw(st.booleans()), draw(st.booleans())


def make_mask(rng, shape, kind):
    frames, joints = shape
    mask = np.ones(shape, bool)
    if kind in ("random", "mixed"):
        mask &= rng.random(shape) > rng.uniform(0, 0.6)
    if kind in ("block", "mixed"):
        for _ in range(rng.integers(1, 4)):
            start, length = rng.integers(0, frames), rng.integers(1, max(2, frames))
            hidden = rng.random(joints) < rng.uniform(0.2, 1.0)
            mask[start:start + length, hidden] = False
    if kind == "limbs":  # whole limbs (both arms, say) hidden for a block of any length
        for _ in range(rng.integers(1, 3)):
            start, length = rng.integers(0, frames), rng.integers(1, max(2, frames))
            limbs = rng.choice(LIMBS, size=rng.integers(1, 4), replace=False)
            mask[start:start + length, skeletons.get("cmu25").limbs(limbs)] = False
    if kind == "alternating":
        hidden = rng.random(joints) < 0.5
        mask[rng.integers(0, 2)::2, hidden] = False
        mask[::2, ~hidden] &= True
    if mask.all():
        mask[rng.integers(0, frames), rng.integers(0, joints)] = False
    return mask


@EXAMPLES
@given(case=cases())
def test_repair_contract_holds_on_real_motion(repairer, motion, case):
    fps, frames, offset, rng, kind, with_confidence, with_noise = case
    source = motion[fps]
    frames = min(frames, len(source))
    start = offset % (len(source) - frames + 1)
    clean = source[start:start + frames]
    mask = make_mask(rng, clean.shape[:2], kind)
    observed = clean + (rng.normal(0, 10, clean.shape).astype(np.float32) if with_noise else 0)
    values = np.where(mask[..., None], observed, np.nan).astype(np.float32)
    confidence = np.where(mask, rng.uniform(0.3, 1.0, mask.shape), 0).astype(np.float32) if with_confidence else None
    try:
        out = repairer.repair(values, confidence=confidence, fps=fps, seed=0)
    except PosefixInputError as exc:
        assert not mask.any(axis=1).any() or "nothing to repair" in str(exc), str(exc)
        return
    assert out.positions.shape == clean.shape and np.isfinite(out.positions).all()
    exact = mask if confidence is None else mask & (confidence >= 1)
    np.testing.assert_array_equal(out.positions[exact], values[exact])
    if not with_noise and confidence is None:
        linear = LinearInterpolation().repair(values).positions
        ours, theirs = r_ade(out.positions, clean, ~mask), r_ade(linear, clean, ~mask)
        assert ours <= 1.1 * theirs, f"{kind} at {fps} fps, {frames} frames: {ours:.2f} mm against linear {theirs:.2f}"
