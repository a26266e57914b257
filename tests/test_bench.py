"""The benchmark reproduces the reference figures of PROTOCOLS.md on the full P1 test windows."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posefix import skeletons
from posefix.baselines import LinearInterpolation, PCACompletion
from posefix.bench.gaps import GAP_KINDS, gap_masks
from posefix.bench.protocols import p1_windows
from posefix.bench.repair import run_repair_bench
from posefix.errors import PosefixInputError

REFERENCE_LINEAR = {"random-joints-0.1": 8.0, "random-joints-0.2": 9.2, "random-joints-0.4": 13.4}
REFERENCE_PCA = {"random-joints-0.1": 7.9, "random-joints-0.2": 8.4, "random-joints-0.4": 11.3}


@pytest.fixture(scope="module")
def records(data_root):
    windows = p1_windows(data_root, task="repair")
    assert len(windows.windows) == 189
    methods = {"linear-interp": LinearInterpolation(), "pca": PCACompletion()}
    return run_repair_bench(windows, methods, patterns=list(REFERENCE_LINEAR))


def _value(records, method, pattern):
    return next(r.value for r in records if r.method == method and r.corruption == pattern and r.metric == "r-ADE")


@pytest.mark.parametrize("pattern", list(REFERENCE_LINEAR))
def test_linear_interpolation_matches_reference_within_5_percent(records, pattern):
    assert _value(records, "linear-interp", pattern) == pytest.approx(REFERENCE_LINEAR[pattern], rel=0.05)


@pytest.mark.parametrize("pattern", list(REFERENCE_PCA))
def test_pca_at_least_as_good_as_reference(records, pattern):
    assert _value(records, "pca", pattern) <= REFERENCE_PCA[pattern]


def test_forecast_windows_are_50_plus_25(data_root):
    windows = p1_windows(data_root, task="forecast")
    assert windows.past.shape[1:] == (50, 25, 3) and windows.target.shape[1:] == (25, 25, 3)


def test_cmu_literature_windows_follow_the_papers_and_carry_the_published_pgbig_row(data_root):
    import numpy as np

    from posefix.adapters import ZeroVelocity
    from posefix.bench.forecast import run_forecast_bench
    from posefix.bench.protocols import cmu_literature_windows
    from posefix.skeletons import CMU_CODE_UNIT_MM

    windows = cmu_literature_windows(data_root, quick=True)
    assert windows.windows.shape[1:] == (35, 25, 3) and windows.full.shape[2] == 38 and windows.observed == 10
    assert list(dict.fromkeys(windows.groups)) == ["basketball", "jumping", "running", "soccer", "walking", "washwindow"]
    assert windows.fps == 60.0 and windows.horizon_fps == 25.0  # 60 Hz frames, called 40 ms apart as the papers do
    walking = windows.windows[windows.groups == "walking"]
    assert 1000 < np.ptp(walking[..., 1]) * CMU_CODE_UNIT_MM < 2500  # code units: a body's height is 1.2-2 m
    records = run_forecast_bench(windows, {"zero-velocity": ZeroVelocity("cmu25", 60.0)}, {}, patterns=[])
    published = {r.metric: r.value for r in records if r.kind == "published"}
    assert published["1000 ms"] == pytest.approx(np.mean([84.1, 125.6, 51.7, 99.9, 33.9, 65.7]))
    ours = {r.metric: r.value for r in records if r.method == "zero-velocity" and r.kind == "deployable"}
    assert ours["80 ms"] < ours["1000 ms"] and published["1000 ms"] < ours["1000 ms"]


def test_speed_bench_sets_each_setting_beside_the_paper_network_with_as_many_samples(data_root):
    from posefix.bench.speed import SPEEDUP, run_speed_bench
    from posefix.models import Repairer

    clean = p1_windows(data_root, task="repair", quick=True).windows[:4]
    records = run_speed_bench(Repairer.from_pretrained("cmu25"), clean, settings=((1, 1),), repeats=1,
                              threads=1)
    timed = {(r.method, r.metric): r for r in records}
    ours = timed[("ddim 1 steps x 1 samples", "ms/window @ batch 1")]
    reference = timed[("reference (paper network, ddpm 50 x 1)", "ms/window @ batch 1")]
    speedup = timed[("ddim 1 steps x 1 samples", SPEEDUP)].value
    assert speedup == pytest.approx(reference.value / ours.value) and speedup > 10


@settings(max_examples=40, deadline=None)
@given(length=st.integers(1, 200), kind=st.sampled_from(GAP_KINDS), seed=st.integers(0, 2**16))
def test_a_gap_hides_its_frames_around_the_middle_third_of_each_piece(length, kind, seed):
    mask = gap_masks((6, 300, 25), kind, length, "cmu25", np.random.default_rng(seed))
    hidden_frames = (~mask).any(axis=2)  # (pieces, frames)
    assert (hidden_frames.sum(axis=1) == length).all()
    starts = hidden_frames.argmax(axis=1)
    centres = starts + length // 2
    assert (centres >= 100).all() and (centres <= 200).all() and (starts + length <= 300).all()
    assert (hidden_frames[np.arange(6)[:, None], starts[:, None] + np.arange(length)]).all()  # one run, not scattered
    hidden_joints = sorted(set(np.nonzero((~mask).any(axis=1))[1]))
    assert hidden_joints == (list(range(25)) if kind == "all" else sorted(skeletons.get("cmu25").limb("right_leg")))


def test_a_gap_longer_than_two_thirds_of_a_piece_is_refused():
    with pytest.raises(PosefixInputError, match="middle third"):
        gap_masks((2, 300, 25), "all", 201, "cmu25", np.random.default_rng(0))
