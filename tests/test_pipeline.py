import numpy as np
import pytest
import torch

from posefix import Pipeline
from posefix.adapters import CallablePredictor, ConstantVelocity, ZeroVelocity
from posefix.baselines import LinearInterpolation
from posefix.errors import PosefixInputError, PosefixModelError
from posefix.stages import RefineStage, RepairResult, RepairStage


class ShiftRefiner(RefineStage):
    """Stand-in refine stage: moves the forecast 1 mm up, so its effect is visible."""

    skeleton = "cmu25"

    def refine_batch(self, observed, forecast):
        return forecast + np.array([0.0, 1.0, 0.0], np.float32)


class RecordingRepair(RepairStage):
    """Stand-in repair stage: fills missing joints with 0 and records what it was given."""

    def repair_batch(self, positions, mask, confidence=None):
        self.seen = (positions.shape, mask.copy())
        return RepairResult(np.where(mask[..., None], positions, 0.0).astype(np.float32), uncertainty=np.zeros(mask.shape))


@pytest.fixture
def observed(walking):
    return walking.positions[:50].copy()


def test_pipeline_runs_every_stage_and_times_them(observed):
    observed[-1, 3] = np.nan
    pre = RecordingRepair()
    out = Pipeline(pre=pre, predictor=ZeroVelocity("cmu25"), post=ShiftRefiner())(observed, horizon=10)
    assert pre.seen[0] == (1, 50, 25, 3) and not pre.seen[1][0, -1, 3]
    assert out.repaired.shape == (50, 25, 3) and (out.repaired[-1, 3] == 0).all()
    np.testing.assert_allclose(out.forecast, np.repeat(out.repaired[-1:], 10, axis=0))
    np.testing.assert_allclose(out.refined - out.forecast, np.broadcast_to([0, 1, 0], out.forecast.shape))
    assert set(out.timings) == {"pre", "predictor", "post"} and out.final is out.refined


def test_batched_input_and_mask_argument(observed):
    batch = np.stack([observed, observed + 10])
    mask = np.ones(batch.shape[:3], bool)
    mask[1, 5:8, 2] = False
    out = Pipeline(pre=LinearInterpolation(), predictor=ConstantVelocity("cmu25"))(batch, mask, horizon=3)
    assert out.forecast.shape == (2, 3, 25, 3) and out.mask.shape == (2, 50, 25)
    velocity = out.repaired[:, -1] - out.repaired[:, -2]
    np.testing.assert_allclose(out.forecast[:, 2], out.repaired[:, -1] + 3 * velocity, rtol=1e-5, atol=1e-3)


def test_predictor_reads_only_its_observed_frames(observed):
    seen = {}

    def record(obs, horizon):
        seen["frames"] = obs.shape[1]
        return obs[:, -1:].repeat(1, horizon, 1, 1)

    Pipeline(predictor=CallablePredictor(record, skeleton="cmu25", observed_frames=10))(observed, horizon=4)
    assert seen["frames"] == 10


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda x: x[..., :2], "shape \\(frames, joints, 3\\)"),
        (lambda x: x[:, :20], "20 joints but skeleton 'cmu25' has 25"),
        (lambda x: x / 1000.0, "look like metres"),
        (lambda x: x[:1], "at least 2"),
        (lambda x: np.where(np.arange(25)[None, :, None] == 3, np.nan, x), "no repair stage"),
        (lambda x: np.where(np.arange(25)[None, :, None] == 3, np.inf, x), "Inf"),
    ],
)
def test_bad_input_is_refused_before_any_work(observed, change, message):
    with pytest.raises(PosefixInputError, match=message):
        Pipeline(predictor=ZeroVelocity("cmu25"))(change(observed), horizon=5)


def test_bad_construction_and_call_arguments(observed):
    with pytest.raises(PosefixInputError, match="Predictor protocol"):
        Pipeline(predictor=lambda x, h: x)
    with pytest.raises(PosefixInputError, match="needs a predictor"):
        Pipeline(post=ShiftRefiner())
    with pytest.raises(PosefixInputError, match="disagree on the skeleton"):
        Pipeline(predictor=ZeroVelocity("h36m22"), post=ShiftRefiner())
    pipe = Pipeline(pre=LinearInterpolation(), predictor=CallablePredictor(lambda o, h: o, skeleton="cmu25", observed_frames=60))
    with pytest.raises(PosefixInputError, match="last 60 observed frames"):
        pipe(observed, horizon=5)
    with pytest.raises(PosefixInputError, match="stages expect 25 fps"):
        Pipeline(predictor=ZeroVelocity("cmu25"))(observed, horizon=5, fps=50)
    with pytest.raises(PosefixInputError, match="mask must have shape"):
        Pipeline(pre=LinearInterpolation(), predictor=ZeroVelocity("cmu25"))(observed, np.ones((50, 24), bool))
    wrong = CallablePredictor(lambda o, h: o[:, :2], skeleton="cmu25", observed_frames=5)
    with pytest.raises(PosefixModelError, match="returned shape"):
        Pipeline(predictor=wrong)(observed, horizon=5)


def test_sequence_input_carries_its_mask_and_rate(walking):
    mask = np.ones(walking.positions.shape[:2], bool)
    mask[-1, :4] = False
    seq = walking.with_positions(walking.positions, mask)
    out = Pipeline(pre=LinearInterpolation(), predictor=ZeroVelocity("cmu25"))(seq, horizon=2)
    np.testing.assert_allclose(out.repaired[-1, :4], walking.positions[-2, :4])
    assert torch.is_tensor(ZeroVelocity().predict(torch.zeros(1, 3, 25, 3), 2))


class JitterRepair(RepairStage):
    """Stand-in stochastic stage: ``samples`` draws of the interpolation moved by seeded noise."""

    stochastic = True
    options = ("samples",)

    def repair(self, positions, mask=None, *, confidence=None, fps=None, seed=None, samples=3):
        base = LinearInterpolation().repair(positions, mask).positions
        draws = base[None] + np.random.default_rng(seed).normal(size=(samples,) + base.shape).astype(np.float32)
        return RepairResult(draws.mean(axis=0), samples=draws)

    def repair_batch(self, positions, mask, confidence=None):
        raise NotImplementedError


def test_repair_options_reach_the_stage_and_its_samples_come_back(observed):
    observed[10:20, 4] = np.nan
    out = Pipeline(pre=JitterRepair())(observed, seed=3, repair_options={"samples": 7})
    direct = JitterRepair().repair(observed, seed=3, samples=7)
    assert out.repaired_samples.shape == (7, 50, 25, 3)
    np.testing.assert_array_equal(out.repaired_samples, direct.samples)
    np.testing.assert_array_equal(out.repaired, direct.positions)
    with pytest.raises(PosefixInputError, match="no option 'steps'"):
        Pipeline(pre=LinearInterpolation())(observed, repair_options={"steps": 2})
    with pytest.raises(PosefixInputError, match="no repair stage"):
        Pipeline(predictor=ZeroVelocity("cmu25"))(np.nan_to_num(observed), repair_options={"samples": 2})
