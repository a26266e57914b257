import numpy as np
import pytest
import torch

import posefix
from posefix import LinearInterpolation
from posefix.adapters import HRIAdapter, PGBIGAdapter, cuda_calls_to, hri_forecast, load_official_checkpoint
from posefix.errors import PosefixInputError, PosefixWeightsError
from posefix.skeletons import CMU_CODE_UNIT_MM
from posefix.testing import AttModelStandIn, MultiStageModelStandIn, last_plus_frame_number, pgbig_options

NO_GPU = not torch.cuda.is_available()


def StandInHRI(in_features=66):
    return AttModelStandIn(in_features, continuation=last_plus_frame_number)


def StandInPGBIG(in_features=66):
    return MultiStageModelStandIn(pgbig_options(in_features), continuation=last_plus_frame_number)


@pytest.fixture
def observed():
    torch.manual_seed(0)
    return torch.randn(2, 60, 22, 3) * 200


def _expected(observed, horizon, unit=1.0):
    steps = torch.arange(1, horizon + 1, dtype=torch.float32).view(1, -1, 1, 1) * unit
    return observed[:, -1:] + steps


def test_hri_reads_last_50_frames_and_assembles_iterations_in_time_order(observed):
    model = StandInHRI()
    adapter = HRIAdapter(model, "h36m22")
    assert adapter.observed_frames == 50 and adapter.fps == 25
    out = adapter.predict(observed, 25)
    torch.testing.assert_close(out, _expected(observed, 25))
    seen = model.seen[-1]
    assert seen.shape == (2, 50, 66)
    torch.testing.assert_close(seen[:, 0].reshape(2, 22, 3), observed[:, -50])  # joint-major, xyz-minor


def test_pgbig_reads_last_10_frames_takes_final_stage_and_continues_past_25(observed):
    model = StandInPGBIG()
    adapter = PGBIGAdapter(model, "h36m22")
    assert adapter.observed_frames == 10
    torch.testing.assert_close(adapter.predict(observed, 25), _expected(observed, 25))
    torch.testing.assert_close(model.seen[0][:, 0].reshape(2, 22, 3), observed[:, -10])
    long = adapter.predict(observed, 30)  # a second, autoregressive pass
    torch.testing.assert_close(long, _expected(observed, 30))
    assert len(model.seen) == 3


def test_cmu_models_work_in_code_units_and_answer_in_mm():
    observed = torch.randn(1, 60, 25, 3) * 300
    adapter = HRIAdapter(StandInHRI(in_features=75), "cmu25")
    assert adapter.fps == 60 and adapter.mm_per_unit == pytest.approx(CMU_CODE_UNIT_MM)
    torch.testing.assert_close(adapter.predict(observed, 10), _expected(observed, 10, CMU_CODE_UNIT_MM), rtol=1e-5, atol=1e-3)


def test_model_state_is_left_as_the_user_had_it(observed):
    model = StandInHRI()
    model.train()
    model.bn.weight.requires_grad_(False)
    HRIAdapter(model, "h36m22").predict(observed, 5)
    assert model.training and not model.bn.weight.requires_grad and model.convQ[0].weight.requires_grad
    assert int(model.bn.num_batches_tracked) == 0  # ran in eval mode: BatchNorm statistics untouched


@pytest.mark.parametrize("make", [StandInHRI, StandInPGBIG], ids=["hri", "pgbig"])
def test_a_batch_of_one_runs_although_batchnorm_fails_on_it_in_training_mode(make):
    model = make().train()
    single = torch.randn(1, 50, 66)
    with pytest.raises(ValueError, match="Expected more than 1 value per channel when training"), cuda_calls_to("cpu"):
        model(single)  # what the real modules do: the stand-ins must not be kinder
    adapter = (HRIAdapter if make is StandInHRI else PGBIGAdapter)(model, "h36m22")
    out = adapter.predict(single.reshape(1, 50, 22, 3), 25)
    torch.testing.assert_close(out, _expected(single.reshape(1, 50, 22, 3), 25))


@pytest.mark.skipif(not NO_GPU, reason="checks what a machine without a GPU does")
def test_hri_code_that_calls_cuda_in_forward_runs_on_the_models_device(observed):
    model = StandInHRI().eval()
    src = observed.reshape(2, 60, 66)[:, -50:]
    with pytest.raises((AssertionError, RuntimeError), match="CUDA"):
        model(src)  # the unmodified official forward on a CPU-only machine
    with pytest.raises((AssertionError, RuntimeError), match="CUDA"):
        HRIAdapter(model, "h36m22", map_cuda=False).predict(observed, 10)
    torch.testing.assert_close(HRIAdapter(model, "h36m22").predict(observed, 10), _expected(observed, 10))
    with cuda_calls_to("cpu"):
        mapped = model(src, input_n=50, output_n=10, itera=1)
    torch.testing.assert_close(hri_forecast(mapped), _expected(observed, 10).reshape(2, 10, 66))
    assert "cuda" not in torch.Tensor.__dict__  # restored on leaving
    with pytest.raises((AssertionError, RuntimeError), match="CUDA"):
        torch.ones(1).cuda()


def test_feature_count_must_fit_the_skeleton():
    with pytest.raises(PosefixInputError, match="takes 75 features a frame, but skeleton 'h36m22' has 22 joints"):
        HRIAdapter(StandInHRI(in_features=75), "h36m22")
    with pytest.raises(PosefixInputError, match="wraps a torch.nn.Module"):
        PGBIGAdapter(object(), "h36m22")


def test_adapters_are_predictors_in_a_pipeline(observed):
    values = observed[0].numpy().copy()
    values[-3:, 4] = np.nan
    pipe = posefix.Pipeline(pre=LinearInterpolation(), predictor=PGBIGAdapter(StandInPGBIG(), "h36m22"))
    out = pipe(values, horizon=25)
    np.testing.assert_allclose(out.forecast[-1] - out.repaired[-1], 25.0, rtol=1e-4)


def test_official_checkpoints_need_an_explicit_trust_flag(tmp_path):
    model = StandInHRI()
    state = {f"module.{k}": v + 1 for k, v in model.state_dict().items()}
    path = tmp_path / "ckpt_best.pth.tar"
    torch.save({"epoch": 3, "lr": 1e-3, "err": np.float64(42.0), "state_dict": state, "optimizer": {}}, path)
    with pytest.raises(PosefixWeightsError, match="trust_pickle=True"):
        load_official_checkpoint(model, path)
    rest = load_official_checkpoint(model, path, trust_pickle=True)
    assert rest["epoch"] == 3 and float(rest["err"]) == 42.0
    torch.testing.assert_close(model.convQ[0].weight, state["module.convQ.0.weight"])


def test_dropin_runs_the_users_evaluation_loop_unchanged_on_missing_joints(observed):
    def evaluate(net, src):  # a user's own loop, written for the original model
        out = net(src, input_n=50, output_n=10, itera=3)
        return out[:, 10:].transpose(1, 2).reshape(src.shape[0], 30, -1)[:, :25]

    model = StandInHRI().eval()  # as the official evaluation scripts leave it
    src = observed.reshape(2, 60, 66)[:, -50:].clone()
    holes = src.clone()
    holes[:, -1, 12:15] = float("nan")
    with cuda_calls_to("cpu"):
        assert torch.isnan(evaluate(model, holes)).any()
    robust = posefix.dropin(model, kind="hri", pre=LinearInterpolation(), skeleton="h36m22")
    out = evaluate(robust, holes)
    assert torch.isfinite(out).all() and out.shape == (2, 25, 66)
    repaired = holes.clone()
    repaired[:, -1, 12:15] = holes[:, -2, 12:15]  # linear interpolation holds the edge
    with cuda_calls_to("cpu"):
        torch.testing.assert_close(out, evaluate(model, repaired))


def test_dropin_calls_the_model_in_the_mode_the_user_left_it():
    robust = posefix.dropin(StandInHRI().train(), kind="hri", pre=LinearInterpolation(), skeleton="h36m22")
    with pytest.raises(ValueError, match="Expected more than 1 value per channel when training"):
        robust(torch.randn(1, 50, 66), input_n=50, output_n=10, itera=1)


class RecordingRepair(LinearInterpolation):
    def repair(self, positions, mask=None, *, confidence=None, fps=None, seed=None):
        self.call = (np.array(positions), fps)
        return super().repair(positions, mask, confidence=confidence, fps=fps)


def test_dropin_tells_the_repair_stage_the_models_units_and_rate():
    stage = RecordingRepair()
    src = torch.randn(1, 50, 75) * 300
    src[0, -1, :3] = float("nan")
    posefix.dropin(StandInHRI(75).eval(), kind="hri", pre=stage)(src, input_n=50, output_n=10, itera=1)
    positions, fps = stage.call
    assert fps == 60.0  # CMU models: the literature's 60 fps, in 0.806 mm code units
    np.testing.assert_allclose(positions[0, 0], src[0, 0].reshape(25, 3).numpy() * CMU_CODE_UNIT_MM, rtol=1e-5)
    posefix.dropin(StandInHRI(75).eval(), kind="hri", pre=stage, mm_per_unit=1.0, fps=25)(src, input_n=50, output_n=10, itera=1)
    assert stage.call[1] == 25.0
    np.testing.assert_allclose(stage.call[0][0, 0], src[0, 0].reshape(25, 3).numpy(), rtol=1e-6)


def test_dropin_refuses_a_refine_stage_at_another_rate():
    refiner = posefix.Refiner.from_pretrained("cmu25")
    with pytest.raises(PosefixInputError, match="refine stage works at 25 fps but the model's frames are 60 fps apart"):
        posefix.dropin(StandInHRI(75).eval(), kind="hri", post=refiner, skeleton="cmu25")
