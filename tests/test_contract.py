"""Every repair stage and every predictor through the same contract checks (posefix.testing)."""

import numpy as np
import pytest
import torch

from posefix import LinearInterpolation, PCACompletion, Pipeline, Repairer
from posefix.adapters import CallablePredictor, ConstantVelocity, HRIAdapter, PGBIGAdapter, ZeroVelocity, load_predictor
from posefix.baselines import ZeroFill
from posefix.errors import PosefixInputError
from posefix.smoothing import OneEuro, SavitzkyGolay
from posefix.testing import AttModelStandIn, MultiStageModelStandIn, check_predictor, check_repair_stage, pgbig_options

STAGES = {
    "linear": LinearInterpolation,
    "pca": PCACompletion,
    "repairer": lambda: Repairer.from_pretrained("cmu25"),
    "savitzky-golay": SavitzkyGolay,
    "one-euro": OneEuro,
}

PREDICTORS = {
    "zero-velocity": lambda: ZeroVelocity("cmu25"),
    "constant-velocity": lambda: ConstantVelocity("cmu25"),
    "callable": lambda: CallablePredictor(lambda o, h: o[:, -1:].repeat(1, h, 1, 1), skeleton="cmu25", observed_frames=3),
    "hri": lambda: HRIAdapter(AttModelStandIn(75), "cmu25", mm_per_unit=1.0, fps=25),
    "pgbig": lambda: PGBIGAdapter(MultiStageModelStandIn(pgbig_options(75)), "cmu25", mm_per_unit=1.0, fps=25),
    "mlp": lambda: load_predictor("mlp"),
    "tcd": lambda: load_predictor("tcd"),
}


@pytest.mark.parametrize("name", STAGES)
def test_repair_stage_contract(name, walking):
    check_repair_stage(STAGES[name](), walking.positions[:60])


@pytest.mark.parametrize("name", PREDICTORS)
def test_predictor_contract(name, walking):
    check_predictor(PREDICTORS[name](), walking.positions[:55])


def test_the_raw_baseline_declares_it_does_not_keep_observations_of_nothing(walking):
    # ZeroFill is the benchmark's "raw" row: observed joints kept, missing ones at the root (0).
    values = walking.positions[:10].copy()
    values[3, 4] = np.nan
    out = ZeroFill().repair(values).positions
    assert (out[3, 4] == 0).all() and np.array_equal(out[~np.isnan(values).any(-1)], values[~np.isnan(values).any(-1)])


def test_the_pipeline_tells_the_repair_stage_the_rate(walking):
    """One entry point, one answer: Pipeline(pre=Repairer) and Repairer.repair agree at any rate."""
    repairer = Repairer.from_pretrained("cmu25")
    values = walking.positions[:100].copy()
    values[::2, 5] = np.nan
    direct = repairer.repair(values, fps=60, seed=0).positions
    piped = Pipeline(pre=repairer)(values, fps=60, seed=0).repaired
    np.testing.assert_array_equal(piped, direct)


def test_stages_made_for_different_rates_are_refused_together():
    from posefix import Refiner

    fast = CallablePredictor(lambda o, h: o[:, -1:].repeat(1, h, 1, 1), skeleton="cmu25", fps=60)
    with pytest.raises(PosefixInputError, match="disagree on the frame rate"):
        Pipeline(pre=LinearInterpolation(), predictor=fast, post=Refiner.from_pretrained("cmu25"))


def test_a_predictor_that_works_in_place_changes_nothing_of_the_callers(walking):
    def in_place(observed, horizon):
        observed += 1000.0
        return observed[:, -1:].repeat(1, horizon, 1, 1)

    values = walking.positions[:20].copy()
    before = values.copy()
    Pipeline(predictor=CallablePredictor(in_place, skeleton="cmu25", observed_frames=5))(values, horizon=3)
    np.testing.assert_array_equal(values, before)
    tensor = torch.from_numpy(values.copy())
    Pipeline(predictor=CallablePredictor(in_place, skeleton="cmu25", observed_frames=5))(tensor, horizon=3)
    np.testing.assert_array_equal(tensor.numpy(), before)
