import json

import numpy as np
import pytest
import torch

from posefix.diffusion import NetworkConfig
from posefix.errors import PosefixWeightsError
from posefix.models.end_correction import EndCorrectionConfig, fit_end_correction
from posefix.models.repairer import Normalisation, Repairer, RepairerConfig
from posefix.train.end_correction import FitEndCorrectionConfig, exact_patterns, fit_repairer_end_correction


def test_the_fit_predicts_the_error_at_the_missing_joints_of_the_last_frames(rng):
    n, frames, joints = 4000, 12, 4
    repaired = rng.normal(0, 30, (n, frames, joints, 3)).cumsum(axis=1)
    mask = rng.random((n, frames, joints)) > 0.4
    # The truth differs from the repair by 0.5 of the last frame's velocity: a function of the last 3 frames.
    velocity = repaired[:, -1] - repaired[:, -2]
    clean = repaired.copy()
    clean[:, -2:] += 0.5 * velocity[:, None]
    config = EndCorrectionConfig(context=3, frames=2, ridge=1e-3, max_gap=11)  # every gap is short enough
    correction = fit_end_correction(repaired, clean, mask, config)
    delta = correction(repaired, mask)
    assert delta.shape == (n, 2, joints, 3)
    missing = ~mask[:, -2:]
    # Here nothing in a window's end tells a missing joint from an observed one (exact, no error), so the
    # correction is the error scaled by how often a joint is missing there (0.4).
    error = (clean - repaired)[:, -2:][missing]
    slope = (delta[missing] * error).sum() / (error ** 2).sum()
    assert slope == pytest.approx(0.4, abs=0.02)
    assert np.abs(delta[missing] - slope * error).mean() < 0.05 * np.abs(error).mean()
    assert (delta[~missing] == 0).all()  # observed joints are never moved


def test_mismatched_shapes_are_refused(rng):
    with pytest.raises(ValueError, match="do not match"):
        fit_end_correction(np.zeros((3, 10, 4, 3)), np.zeros((3, 10, 4, 3)), np.ones((3, 9, 4), bool), EndCorrectionConfig())


@pytest.fixture
def corrected(walking):
    norm = Normalisation(mean_pose=walking.positions.mean(0).tolist(), position_scale=100.0, residual_scale_by_span=[30.0] * 51)
    config = RepairerConfig(network=NetworkConfig(kind="frames", width=32, depth=1, heads=4), normalisation=norm,
                            end_correction=EndCorrectionConfig(context=3, frames=2, max_gap=3))
    model = Repairer(config)
    with torch.no_grad():
        model.end_correction.linear.bias.fill_(10.0)  # moves every missing coordinate of the last two frames by 10 mm
    plain = Repairer(config.model_copy(update={"end_correction": None}), model.network)
    values = walking.positions[:50].copy()
    values[-3:, 5:8] = np.nan
    values[-4:, 9] = np.nan  # hidden longer than max_gap (3) at the end: a forecast of its own, left alone
    values[10:12, 2] = np.nan
    return model, plain, values


def test_the_correction_moves_only_the_missing_joints_of_the_last_frames_hidden_briefly(corrected):
    model, plain, values = corrected
    a = model.repair(values, seed=0, keep_lengths=False)
    b = plain.repair(values, seed=0, keep_lengths=False)
    moved = np.zeros(values.shape[:2], bool)
    moved[-2:, 5:8] = True
    np.testing.assert_allclose((a.positions - b.positions)[moved], 10.0, atol=1e-4)
    np.testing.assert_array_equal(a.positions[~moved], b.positions[~moved])
    np.testing.assert_allclose(a.uncertainty, b.uncertainty, atol=1e-4)  # every sample moves alike


def test_a_noisy_observation_keeps_its_repair(corrected):
    model, plain, values = corrected
    confidence = np.where(np.isnan(values[..., 0]), 0.0, 0.5)
    a = model.repair(values, confidence=confidence, seed=0).positions
    np.testing.assert_array_equal(a, plain.repair(values, confidence=confidence, seed=0).positions)


def test_the_correction_is_saved_and_loaded_with_the_network(corrected, tmp_path):
    from safetensors.torch import load_file, save_file

    from posefix.hub import sha256_of

    model, _, values = corrected
    folder = model.save_pretrained(tmp_path / "model")
    loaded = Repairer.from_pretrained(folder)
    assert loaded.config.end_correction == model.config.end_correction
    np.testing.assert_allclose(loaded.repair(values, seed=0).positions, model.repair(values, seed=0).positions, atol=0.05)
    tensors = load_file(folder / "model.safetensors")
    assert {"end_correction.linear.weight", "end_correction.linear.bias"} <= set(tensors)
    tensors.pop("end_correction.linear.bias")
    save_file(tensors, folder / "model.safetensors")
    config = json.loads((folder / "config.json").read_text())
    config["weights_sha256"] = sha256_of(folder / "model.safetensors")
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(PosefixWeightsError, match="Missing key"):
        Repairer.from_pretrained(folder)


def test_exact_patterns_keep_the_training_repeats():
    assert exact_patterns(["random-joints", "leg-arm", "leg-arm", "gauss-25", "estimator", "random-joints-0.3"]) == [
        "random-joints", "leg-arm", "leg-arm", "random-joints-0.3"]


def test_fitting_on_train_windows_writes_a_loadable_corrected_repairer(tmp_path, data_root):
    config = FitEndCorrectionConfig(repairer="cmu25", out=str(tmp_path / "ends"), data=str(data_root), stride=50,
                                    phases=[0.0], speeds=[1.0], held_out=["walking/walking_5"],
                                    correction=EndCorrectionConfig(context=3, frames=2, ridge=10.0))
    folder = fit_repairer_end_correction(config, progress=False)
    model = Repairer.from_pretrained(folder)
    record = model.config.training["end_correction"]
    assert model.config.end_correction.context == 3 and record["held_out"] == ["walking/walking_5"]
    assert record["patterns"] == exact_patterns(Repairer.from_pretrained("cmu25").config.training["patterns"])
    # In-sample, the fit lowers the error it was fitted on.
    assert record["last_frame_error_mm"]["after"] < record["last_frame_error_mm"]["before"]
