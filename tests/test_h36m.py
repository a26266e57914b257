"""Human3.6M protocols: the literature's windows exactly, checked against the published Zero-Velocity rows."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import unpack_h36m

from posefix.adapters import ZeroVelocity
from posefix.bench.forecast import run_forecast_bench
from posefix.bench.protocols import h36m_windows, protocol_mpjpe
from posefix.bench.published import HORIZONS, ZERO_VELOCITY
from posefix.errors import PosefixInputError



@pytest.fixture(scope="module")
def h36m_root(tmp_path_factory):
    return unpack_h36m(tmp_path_factory.mktemp("h36m"), "S5")


@pytest.fixture(scope="module")
def setting_b(h36m_root):
    return h36m_windows(h36m_root, protocol="h36m22@25fps")


def test_setting_b_has_256_windows_for_each_action_with_both_sub_actions(setting_b):
    actions = list(dict.fromkeys(setting_b.groups))
    assert actions == ["walking", "eating", "smoking", "greeting", "phoning", "posing", "purchases", "sitting",
                       "takingphoto", "walkingdog", "walkingtogether"]
    assert setting_b.windows.shape == (11 * 256, 75, 22, 3) and setting_b.full.shape == (11 * 256, 75, 32, 3)
    assert all((setting_b.groups == a).sum() == 256 for a in actions)


@pytest.mark.parametrize("action", ["walking", "eating", "smoking", "greeting", "phoning", "posing", "purchases",
                                    "sitting", "takingphoto", "walkingdog", "walkingtogether"])
def test_zero_velocity_equals_the_published_row_of_every_action(setting_b, action):
    chosen = setting_b.groups == action
    subset = replace(setting_b, windows=setting_b.windows[chosen], groups=setting_b.groups[chosen], full=setting_b.full[chosen])
    forecast = np.repeat(subset.past[:, -1:], 25, axis=1)
    ours = protocol_mpjpe(subset, forecast, HORIZONS)
    np.testing.assert_allclose([ours[ms] for ms in HORIZONS], ZERO_VELOCITY[action], atol=0.051)


def test_the_benchmark_scores_the_protocol_and_sets_the_published_rows_beside(setting_b):
    quick = replace(setting_b, windows=setting_b.windows[::8], groups=setting_b.groups[::8], full=setting_b.full[::8])
    records = run_forecast_bench(quick, {"zero-velocity": ZeroVelocity("h36m22")}, {}, patterns=[])
    published = [r for r in records if r.kind.startswith("published")]
    assert {r.method.split(" (")[0] for r in published} == {"published: zero-velocity", "published: HRI",
                                                             "published: PGBIG", "published: DePOSit TCD oracle best-of-5"}
    oracle = [r for r in published if "oracle" in r.method]
    assert oracle and all(r.kind == "published oracle best-of-5" for r in oracle)


def test_setting_c_reads_25_frames_later_on_17_joints(h36m_root, setting_b):
    setting_c = h36m_windows(h36m_root, protocol="h36m17@25fps")
    assert setting_c.windows.shape == (11 * 256, 50, 17, 3) and setting_c.observed == 25
    np.testing.assert_array_equal(setting_c.full, setting_b.full[:, 25:])


def test_a_folder_without_the_test_subject_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no ./data/h36m to fall back on
    monkeypatch.delenv("POSEFIX_H36M", raising=False)
    with pytest.raises(PosefixInputError, match="unpack.sh"):
        h36m_windows(tmp_path)


def test_setting_c_repair_windows_reproduce_the_reference_linear_interpolation(h36m_root):
    from posefix.baselines import LinearInterpolation
    from posefix.bench.protocols import protocol_windows
    from posefix.bench.repair import run_repair_bench

    windows = protocol_windows("h36m17@25fps", h36m_root, task="repair", quick=True)  # every 4th: 704 windows
    assert windows.windows.shape == (704, 25, 17, 3)
    patterns = ["random-joints-0.1", "random-joints-0.2", "random-joints-0.3", "random-joints-0.4"]
    records = run_repair_bench(windows, {"linear-interp": LinearInterpolation()}, patterns=patterns)
    ours = [next(r.value for r in records if r.corruption == p and r.metric == "r-ADE") for p in patterns]
    np.testing.assert_allclose(ours, [3.1, 3.6, 4.3, 5.3], atol=0.2)  # PROTOCOLS.md, one random mask draw


def test_setting_c_scores_its_17_joints_without_pasting(h36m_root):
    from posefix.metrics import mpjpe_per_frame

    setting_c = h36m_windows(h36m_root, protocol="h36m17@25fps")
    forecast = np.repeat(setting_c.past[:, -1:], 25, axis=1)
    walking = setting_c.groups == "walking"
    subset = replace(setting_c, windows=setting_c.windows[walking], groups=setting_c.groups[walking], full=setting_c.full[walking])
    ours = protocol_mpjpe(subset, forecast[walking], (1000,))
    assert ours[1000] == pytest.approx(mpjpe_per_frame(forecast[walking], setting_c.target[walking])[-1])


def test_setting_c_repair_table_sets_the_published_rows_beside(h36m_root, tmp_path):
    import json

    from typer.testing import CliRunner

    from posefix.cli import app

    out = tmp_path / "repair.json"
    result = CliRunner().invoke(app, ["bench", "--protocol", "h36m17@25fps", "--task", "repair", "--quick", "--model", "none",
                                      "--corruption", "random-joints-0.1", "--corruption", "leg-arm", "--data", str(h36m_root),
                                      "--json", str(out)])
    assert result.exit_code == 0, result.output
    rows = {(r["method"], r["corruption"]): r for r in json.loads(out.read_text()) if r["metric"] == "r-ADE"}
    oracle = rows[("published: DePOSit oracle best-of-5 (DePOSit, ICRA 2023)", "random-joints-0.1")]
    assert oracle["value"] == 2.2 and oracle["kind"] == "published oracle best-of-5"
    assert rows[("published: MT-GCN (DePOSit, ICRA 2023)", "random-joints-0.1")]["value"] == 8.6
    assert ("published: MT-GCN (DePOSit, ICRA 2023)", "leg-arm") not in rows  # nothing published for that pattern
    assert rows[("linear-interp", "random-joints-0.1")]["value"] == pytest.approx(3.1, abs=0.2)


def test_setting_c_repair_windows_at_50_fps_are_the_same_seconds_with_every_frame(h36m_root):
    from posefix.bench.protocols import protocol_windows

    at_25 = protocol_windows("h36m17@25fps", h36m_root, task="repair", quick=True)
    at_50 = protocol_windows("h36m17@25fps", h36m_root, task="repair", quick=True, fps=50.0)
    assert at_50.windows.shape == (704, 50, 17, 3) and at_50.fps == 50.0 and at_50.observed == 50
    assert at_50.protocol == "h36m17@25fps windows at 50 fps"
    np.testing.assert_array_equal(at_50.windows[:, ::2], at_25.windows)  # the 25 Hz frames are every 2nd of the file's
    with pytest.raises(PosefixInputError, match="--task repair"):
        protocol_windows("h36m17@25fps", h36m_root, task="forecast", fps=50.0)
