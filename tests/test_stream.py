"""Live repair: one frame at a time, causal, bounded, from Python and from standard input."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from posefix import Repairer, Stream
from posefix.adapters import ZeroVelocity
from posefix.baselines import LinearInterpolation
from posefix.bench.repair import corrupt_windows
from posefix.errors import PosefixInputError
from posefix.metrics import joint_errors


@pytest.fixture(scope="module")
def repairer():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture(scope="module")
def occluded(walking):
    frames = walking.positions[:80].copy()
    frames[::4, 10] = np.nan  # the left hand flickers
    frames[40:55, 20:23] = np.nan  # a foot lost for 15 frames
    return frames


def test_each_frame_is_repaired_from_the_past_only(repairer, occluded):
    first, second = Stream(repairer), Stream(repairer)
    other_future = occluded.copy()
    other_future[50:] = occluded[50:] + 300.0  # what comes later differs
    for t in range(60):
        a, b = first.push(occluded[t]), second.push(other_future[t])
        if t < 50:
            np.testing.assert_array_equal(a.position, b.position)
        assert np.isfinite(a.position).all()
        seen = np.isfinite(occluded[t]).all(axis=-1)
        np.testing.assert_array_equal(a.position[seen], occluded[t][seen])  # observed joints kept
    assert len(first.held()[0]) == repairer.config.window  # memory bounded by the window


def test_the_newest_frame_is_repaired_close_to_the_offline_repair(repairer, occluded, walking):
    live = Stream(repairer)
    errors = []
    for t in range(len(occluded)):
        out = live.push(occluded[t])
        missing = ~np.isfinite(occluded[t]).all(axis=-1)
        if missing.any() and t >= 10:
            errors.append(np.linalg.norm(out.position[missing] - walking.positions[t][missing], axis=-1).mean())
    assert np.mean(errors) < 60.0  # mm, from the past alone (a foot hidden for 0.6 s included)


def test_stream_forecasts_from_the_frames_held(repairer, occluded):
    live = Stream(repairer)
    for t in range(60):
        live.push(occluded[t])
    forecast = live.forecast(ZeroVelocity("cmu25"), 10)
    assert forecast.shape == (10, 25, 3) and np.isfinite(forecast).all()


def test_bad_frames_are_refused(repairer):
    live = Stream(repairer)
    live.push(np.zeros((25, 3)))
    with pytest.raises(PosefixInputError, match="25 joints a frame"):
        live.push(np.zeros((17, 3)))
    with pytest.raises(PosefixInputError, match=r"\(joints, 3\)"):
        live.push(np.zeros((25, 2)))
    with pytest.raises(PosefixInputError, match=r"in \[0, 1\]"):
        live.push(np.zeros((25, 3)), confidence=np.full(25, 2.0))
    with pytest.raises(PosefixInputError, match="no option"):
        Stream(repairer, nonsense=1)


def test_a_skeleton_name_streams_its_narrow_stream_model_and_repairs_offline_with_its_offline_model():
    from posefix.hub import resolve, stream_model

    for skeleton, window in (("cmu25", 25), ("h36m17", 25)):
        assert resolve(skeleton, "repairer").name == f"{skeleton}-repairer"
        assert stream_model(skeleton) == f"{skeleton}-stream-repairer"
        live, offline = Stream.from_pretrained(skeleton), Repairer.from_pretrained(skeleton)
        assert live.window == window and live.stage.skeleton == skeleton
        assert live.stage.network.config.width < offline.network.config.width
    assert stream_model("h36m22") == "h36m22"  # no stream model shipped: the offline one plays
    assert stream_model("cmu25-repairer") == "cmu25-repairer"  # a model named plays as named
    assert Stream.from_pretrained("cmu25-repairer").window == 50


def test_repair_stream_reads_standard_input_and_writes_each_frame(occluded):
    lines = "".join(json.dumps([None if not np.isfinite(j).all() else j.tolist() for j in frame]) + "\n"
                    for frame in occluded[:30])
    result = subprocess.run([sys.executable, "-m", "posefix.cli", "repair", "--stream"], input=lines, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    records = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["frame"] for r in records] == list(range(30))
    assert np.isfinite(np.array(records[-1]["positions"])).all() and len(records[-1]["positions"]) == 25
    # The default model (cmu25) plays the cmu25 stream model, as posefix.Stream.from_pretrained does.
    live = Stream.from_pretrained("cmu25")
    expected = [live.push(frame).position for frame in occluded[:30]]
    np.testing.assert_allclose([r["positions"] for r in records], expected, atol=0.01)
    bad = subprocess.run([sys.executable, "-m", "posefix.cli", "repair", "--stream"], input="[[1, 2, 3]\n",
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "line 1: not JSON" in bad.stderr


def test_repair_stream_npy(occluded, tmp_path):
    import io

    buffer = io.BytesIO()
    for frame in occluded[:20]:
        np.lib.format.write_array(buffer, frame.astype(np.float32))
    result = subprocess.run([sys.executable, "-m", "posefix.cli", "repair", "--stream", "--stream-format", "npy"],
                            input=buffer.getvalue(), capture_output=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    out = io.BytesIO(result.stdout)
    frames = [np.lib.format.read_array(out) for _ in range(20)]
    assert all(f.shape == (25, 3) and np.isfinite(f).all() for f in frames)


def test_the_network_clock_times_the_forward_passes_run_inside_it(repairer):
    from posefix.bench.stream import network_clock

    inputs, t = torch.zeros(1, 50, 25, 8), torch.full((1,), 49)
    with torch.inference_mode():
        repairer.network(inputs, t)  # outside: not counted
        with network_clock(repairer) as spent:
            assert spent[0] == 0
            start = time.perf_counter()
            repairer.network(inputs, t)
            once = spent[0]
            repairer.network(inputs, t)
            elapsed = time.perf_counter() - start
        total = spent[0]
        repairer.network(inputs, t)  # after: not counted
    assert 0 < once < total <= elapsed and spent[0] == total
    with network_clock(LinearInterpolation()) as spent:  # a stage with no network
        assert spent == [0.0]


def test_a_stream_runs_the_repairer_with_fewer_projection_sweeps(repairer, occluded):
    from posefix.models.repairer import STREAM_RIGID_SWEEPS
    from posefix.rigid import SWEEPS

    assert Stream(repairer).stage.rigid_sweeps == STREAM_RIGID_SWEEPS < SWEEPS == repairer.rigid_sweeps
    assert Stream(repairer, stream_settings=False).stage is repairer
    linear = LinearInterpolation()
    assert Stream(linear).stage is linear  # a stage with no stream settings runs as it is
    window = occluded[:50]
    full = repairer.repair(window, seed=0).positions
    fewer = repairer.with_rigid_sweeps(STREAM_RIGID_SWEEPS).repair(window, seed=0).positions
    change = np.linalg.norm(fewer - full, axis=-1)
    assert 0 < change.mean() < 1.0  # mm; the sweeps creep on (a joint of this window moves 19 mm from 10 to 30 sweeps)
    assert repairer.without("mirroring").with_rigid_sweeps(3).without("end-correction").rigid_sweeps == 3
    for bad in (0, 2.5, True):
        with pytest.raises(PosefixInputError, match="sweeps"):
            repairer.with_rigid_sweeps(bad)


def test_the_stream_benchmark_times_the_stream_settings_beside_the_stage_as_given(repairer, walking):
    from posefix.bench.protocols import WindowSet
    from posefix.bench.stream import run_stream_bench

    clean = np.stack([walking.positions[:50], walking.positions[25:75]])
    windows = WindowSet("cmu25@25fps", 50, 0, 25.0, "cmu25", clean)
    threads = torch.get_num_threads()
    records = run_stream_bench(windows, repairer, patterns=["leg-arm"], every=1, threads=threads)
    by = {(r.method, r.metric): r.value for r in records}
    for method in ("stream (1 sample)", "stream (1 sample), offline settings"):
        assert by[(method, "ms per frame (median)")] > 0
        assert 0 < by[(method, "newest-frame r-ADE (mm)")] < 100
        # Every push of a frame with a hidden joint runs the network once; the rest of the time is the steps around it.
        assert 5 < by[(method, "share of the time in the network (%)")] < 95
    # Both play the same frames; the offline repair they are set beside is the same.
    assert by[("stream (1 sample)", "offline r-ADE, same frames (mm)")] == by[("stream (1 sample), offline settings",
                                                                              "offline r-ADE, same frames (mm)")]
    # These windows fill the stream only at their last frame: there the stream as given repairs the whole window.
    observed, mask = corrupt_windows(clean, "leg-arm", "cmu25", 0)
    last = [joint_errors(repairer.repair(observed[w], mask[w], samples=1, seed=0).positions[-1], clean[w, -1])[~mask[w, -1]]
            for w in range(len(clean))]
    assert by[("stream (1 sample), offline settings", "newest-frame r-ADE, full window held (mm)")] == pytest.approx(
        np.concatenate(last).mean(), rel=1e-5)


def test_the_stream_benchmark_plays_a_stream_model_beside_its_offline_model(repairer, walking):
    from posefix.bench.protocols import WindowSet
    from posefix.bench.stream import run_stream_bench

    narrow = Repairer.from_pretrained("cmu25-stream-repairer")
    clean = walking.positions[None, :50]
    windows = WindowSet("cmu25@25fps", 50, 0, 25.0, "cmu25", clean)
    records = run_stream_bench(windows, narrow, patterns=["leg-arm"], every=1, threads=torch.get_num_threads(),
                               compare={"cmu25": repairer}, reference=repairer)
    by = {(r.method, r.metric): r.value for r in records}
    played = ("stream (1 sample)", "stream (1 sample), offline settings", "cmu25: stream (1 sample)")
    assert {r.method for r in records} == set(played)
    observed, mask = corrupt_windows(clean, "leg-arm", "cmu25", 0)
    offline = repairer.repair(observed[0], mask[0], samples=1, seed=0).positions
    hidden = [t for t in range(1, 50) if not mask[0, t].all()]
    expected = np.concatenate([joint_errors(offline[t], clean[0, t])[~mask[0, t]] for t in hidden]).mean()
    for method in played:  # every row is set beside the offline model's repair of the same frames
        assert by[(method, "offline r-ADE, same frames (mm)")] == pytest.approx(expected, rel=1e-5)
    # The narrow model holds 25 frames, the offline one 50: both are scored "full window held" where both are, the
    # last frame of these windows.
    live = Stream(narrow)
    newest = [live.push(frame).position for frame in observed[0]][-1]
    assert by[("stream (1 sample)", "newest-frame r-ADE, full window held (mm)")] == pytest.approx(
        joint_errors(newest, clean[0, -1])[~mask[0, -1]].mean(), rel=1e-5)
