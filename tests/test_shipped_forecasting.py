"""The shipped TCD and Refiner on real P1 test windows (a quick subset), beside the baselines."""

import numpy as np
import pytest

from posefix.adapters import ConstantVelocity, ZeroVelocity
from posefix.bench.forecast import run_forecast_bench
from posefix.bench.protocols import p1_windows
from posefix.io import load, save
from posefix.metrics import HORIZON_MS
from posefix.models import TCD, Refiner, Repairer

from test_cli import run


@pytest.fixture(scope="module")
def records(data_root):
    windows = p1_windows(data_root, task="forecast", quick=True)
    return run_forecast_bench(windows, {"zero-velocity": ZeroVelocity(), "constant-velocity": ConstantVelocity()},
                              {"repairer": Repairer.from_pretrained("cmu25")}, refiner=Refiner.from_pretrained("cmu25"),
                              tcd=TCD.from_pretrained("cmu25"), patterns=["leg-arm"])


def value(records, method, condition, ms):
    return next(r.value for r in records if r.method == method and r.corruption == condition and r.metric == f"{ms} ms")


@pytest.mark.parametrize("ms", HORIZON_MS)
def test_tcd_beats_both_baselines_on_clean_input(records, ms):
    assert value(records, "tcd", "clean", ms) < min(value(records, "zero-velocity", "clean", ms),
                                                    value(records, "constant-velocity", "clean", ms))


def test_tcd_reads_occluded_input_almost_as_well_as_clean(records):
    clean = value(records, "tcd", "clean", 1000)
    assert value(records, "tcd (reads the corrupted input)", "leg-arm", 1000) < 1.1 * clean


@pytest.mark.parametrize("predictor", ["zero-velocity", "constant-velocity"])
def test_generic_refiner_improves_the_baselines_at_long_horizons(records, predictor):
    for ms in (320, 560, 1000):
        assert value(records, f"{predictor} + refiner", "clean", ms) < value(records, predictor, "clean", ms)
        assert value(records, f"repairer + {predictor} + refiner", "leg-arm", ms) < value(records, f"repairer + {predictor}", "leg-arm", ms)


@pytest.mark.parametrize("predictor", ["zero-velocity", "constant-velocity"])
def test_the_horizon_blend_never_makes_a_predictor_worse(records, predictor):
    for ms in HORIZON_MS:
        assert value(records, f"{predictor} + refiner", "clean", ms) <= value(records, predictor, "clean", ms) + 0.05, ms


def test_oracle_and_timing_rows_are_labelled(records):
    oracle = [r for r in records if "oracle" in r.method]
    assert oracle and all(r.kind == "oracle best-of-5" for r in oracle)
    timing = {r.metric for r in records if r.kind == "timing" and r.method == "repairer + zero-velocity + refiner"}
    assert timing == {"pre ms/window", "predictor ms/window", "post ms/window"}


def test_cli_predicts_with_tcd_and_refines(tmp_path, walking):
    source = save(tmp_path / "walk.npz", walking.with_positions(walking.positions[:50], walking.mask[:50]))
    out = run("predict", source, "--predictor", "tcd", "--refine", "-o", tmp_path / "f.npz")
    assert out.returncode == 0, out.stderr
    result = load(tmp_path / "f.npz")
    assert result.extras["forecast"].shape == (25, 25, 3) and result.extras["refined"].shape == (25, 25, 3)
    out = run("plot", tmp_path / "f.npz", "-o", tmp_path / "f.png")
    assert out.returncode == 0 and (tmp_path / "f.png").stat().st_size > 1000


def test_tcd_short_block_mirrors_occlusions_of_the_other_side(data_root):
    from posefix.bench.repair import corrupt_windows

    short = TCD.from_pretrained("cmu25").short
    assert short.config.occluded_limbs == ["left_arm", "right_leg"]
    past = p1_windows(data_root, task="forecast", quick=True).past
    for pattern, mirrored in (("leg-arm", False), ("leg-arm-mirrored", True), ("structured-leg-mirrored", True)):
        _, mask = corrupt_windows(past, pattern, "cmu25", seed=0)
        block = np.concatenate([mask, np.zeros((len(mask), short.config.future_frames, mask.shape[2]), dtype=bool)], axis=1)
        assert (short.mirrored_windows(block) == mirrored).all(), pattern
