"""The Repairer's inference steps are named in its config and can be switched off one at a time; it offers only
the samplers it was trained for; its calibrated uncertainty is a radius fitted by bin."""

import json

import numpy as np
import pytest
import torch
from pydantic import ValidationError
from scipy.stats import spearmanr
from typer.testing import CliRunner

from posefix import Repairer
from posefix.cli import app
from posefix.errors import PosefixInputError
from posefix.models.calibration import UncertaintyCalibration, noise_level
from posefix.metrics import joint_errors
from posefix.models.repairer import INFERENCE_STEPS, NOISY_CONFIDENCE, RepairerConfig
from posefix.rigid import measured_lengths
from posefix.train.calibration import fit_base, fit_factors


@pytest.fixture(scope="module")
def shipped():
    return Repairer.from_pretrained("cmu25")


@pytest.fixture(scope="module")
def occluded(walking):
    clean = walking.positions[:50].astype(np.float32)
    mask = np.ones(clean.shape[:2], bool)
    mask[15:45, 10:16] = False  # a long gap on a few joints
    mask[::3, 2] = False
    return clean, mask


def _with(model: Repairer, **update) -> Repairer:
    copy = Repairer(model.config.model_copy(update=update), model.network)
    copy.end_correction = model.end_correction
    return copy


def test_a_model_trained_at_the_noisiest_step_offers_one_step_only(shipped, occluded):
    clean, mask = occluded
    assert shipped.offered_steps() == list(range(1, 51))  # trained on every step
    noisiest = _with(shipped, trained_from_step=49)
    assert noisiest.offered_steps() == [1]
    with pytest.raises(PosefixInputError, match=r"steps=5 is not offered.*49-49.*use steps 1"):
        noisiest.repair(clean, mask, steps=5)
    assert np.isfinite(noisiest.repair(clean, mask, steps=1, seed=0).positions).all()


def test_every_step_is_listed_in_order_and_unknown_ones_are_refused(shipped):
    assert shipped.config.inference == list(INFERENCE_STEPS)
    raw = json.loads(shipped.config.model_dump_json())
    with pytest.raises(ValidationError, match="unknown inference step 'mirror'"):
        RepairerConfig.model_validate({**raw, "inference": ["mirror"]})
    with pytest.raises(ValidationError, match="in that order"):
        RepairerConfig.model_validate({**raw, "inference": ["end-correction", "rigid-projection"]})
    with pytest.raises(PosefixInputError, match="unknown inference step"):
        shipped.without("nothing")


def test_switching_off_rigid_projection_lets_bones_stretch(shipped, occluded):
    clean, mask = occluded
    rigid = shipped.config.rigid
    full = shipped.repair(clean, mask, seed=0).positions
    loose = shipped.without("rigid-projection").repair(clean, mask, seed=0).positions
    assert "rigid-projection" not in shipped.without("rigid-projection").config.inference
    reference = measured_lengths(rigid, clean[None], np.ones_like(mask)[None], 1.0)[0][0]

    def stretch(positions):
        a, b = np.array(rigid.pairs).T
        return np.abs(np.linalg.norm(positions[:, a] - positions[:, b], axis=-1) - reference).mean()

    assert stretch(full) < 0.3 * stretch(loose)
    np.testing.assert_array_equal(full[mask], clean[mask])  # observed joints kept either way
    np.testing.assert_array_equal(loose[mask], clean[mask])


def test_observations_whose_bones_stretch_reach_the_network_as_noisy_and_are_kept_as_given(shipped, occluded, rng):
    clean, mask = occluded
    noisy = np.where(mask[..., None], clean + rng.normal(0.0, 30.0, clean.shape).astype(np.float32), np.nan)
    confidences = []
    hook = shipped.network.register_forward_pre_hook(lambda module, inputs: confidences.append(inputs[0][..., 7].clone()))
    try:
        exact = shipped.repair(clean, mask, seed=0, samples=1)
        detected = shipped.repair(noisy, mask, seed=0, samples=1)
        undetected = shipped.without("stretch-noise-detection").repair(noisy, mask, seed=0, samples=1)
    finally:
        hook.remove()
    seen = torch.from_numpy(mask)[None]
    assert torch.all(confidences[0][seen] == 1.0)  # exact input: the bones hold
    assert torch.all(confidences[1][seen] == NOISY_CONFIDENCE)
    assert torch.all(confidences[2][seen] == 1.0)
    assert torch.all(confidences[1][~seen] == 0.0)
    np.testing.assert_array_equal(detected.positions[mask], noisy[mask])  # not denoised: kept as given
    np.testing.assert_array_equal(exact.positions[mask], clean[mask])
    # Read as noisy, the missing joints follow the noise of their neighbours less.
    missing = ~mask
    assert (joint_errors(detected.positions, clean)[missing].mean()
            < 0.9 * joint_errors(undetected.positions, clean)[missing].mean())


def test_active_steps_leave_out_what_a_model_lacks(shipped):
    assert "calibrated-uncertainty" not in shipped.active_steps()  # it has no calibration
    assert "mirroring" in shipped.active_steps()  # it was trained on one side's limbs
    both_sides = _with(shipped, occluded_limbs=["left_arm", "right_leg", "right_arm", "left_leg"])
    assert "mirroring" not in both_sides.active_steps()


def test_noise_level_separates_clean_motion_from_noisy_observations(walking):
    clean = walking.positions[None, :50].astype(np.float32)
    mask = np.ones(clean.shape[:3], bool)
    noisy = clean + np.random.default_rng(0).normal(0, 25, clean.shape).astype(np.float32)
    assert noise_level(clean, mask)[0] < 10 < 50 < noise_level(noisy, mask)[0]


def test_fitted_factors_cover_the_stated_fraction_in_every_bin():
    rng = np.random.default_rng(0)
    span = rng.integers(1, 40, 20000)
    level = np.where(rng.random(20000) < 0.5, 3.0, 80.0)
    truth = 1.0 + 0.1 * span + (level > 10) * 5.0  # how wide errors are, per entry
    ratio = np.abs(rng.normal(0, 1, 20000)) * truth
    factors = fit_factors(ratio, span, level, np.ones(20000), [1, 5, 20], [0.0, 10.0], 0.9, 30)
    calibration = UncertaintyCalibration(span_edges=[1, 5, 20], noise_edges=[0.0, 10.0], factors=factors)
    inside = ratio <= calibration.radius(np.zeros(20000), span, level)
    for low in (3.0, 80.0):
        for lo, hi in ((1, 5), (5, 20), (20, 40)):
            cell = (level == low) & (span >= lo) & (span < hi)
            assert abs(inside[cell].mean() - 0.9) < 0.02
    assert factors[1][0] > factors[0][0] and factors[0][2] > factors[0][0]  # noisier and longer gaps get wider radii


def test_the_fitted_base_finds_how_speed_and_joint_widen_errors_and_keeps_coverage_by_speed():
    rng = np.random.default_rng(1)
    n, joints = 30000, 5
    span, level = rng.integers(1, 30, n).astype(float), np.full(n, 3.0)
    spread, speed = rng.uniform(0.5, 3.0, n), rng.uniform(0.0, 2000.0, n)
    joint = rng.integers(0, joints, n)
    scales = np.array([1.0, 1.0, 2.0, 0.5, 1.0])
    error = np.abs(rng.normal(0, 1, n)) * (1 + speed / 100) ** 0.5 * scales[joint] * (1 + 0.1 * span)
    fitted = fit_base(error, spread, span, level, speed, joint, np.ones(n), joints, with_speed=True, per_joint=True)
    assert fitted["speed_exponent"] == pytest.approx(0.5, abs=0.05) and abs(fitted["spread_exponent"]) < 0.05
    assert fitted["joint_scales"][2] / fitted["joint_scales"][3] == pytest.approx(4.0, rel=0.1)
    base = UncertaintyCalibration(span_edges=[1], noise_edges=[0.0], factors=[[1.0]], **fitted)
    factors = fit_factors(error / base.base(spread, speed, joint), span, level, np.ones(n), [1, 10], [0.0], 0.9, 30)
    calibration = base.model_copy(update={"span_edges": [1, 10], "factors": factors})
    inside = error <= calibration.radius(spread, span, level, speed, joint)
    for lo, hi in ((0, 200), (200, 800), (800, 2000)):
        assert abs(inside[(speed >= lo) & (speed < hi)].mean() - 0.9) < 0.02  # slow and fast joints alike
    # Neither asked for: the base is the spread + 1 mm, as calibrations fitted before these terms.
    assert fit_base(error, spread, span, level, speed, joint, np.ones(n), joints, with_speed=False, per_joint=False) == {}
    np.testing.assert_allclose(UncertaintyCalibration(span_edges=[1], noise_edges=[0.0], factors=[[2.0]]).radius(
        spread, span, level, speed, joint), 2.0 * (spread + 1.0), rtol=1e-5)


def test_span_and_noise_in_the_base_rank_the_errors_within_a_bin():
    rng = np.random.default_rng(2)
    n, joints = 30000, 3
    span, level = rng.integers(1, 40, n).astype(float), rng.uniform(0.0, 8.0, n)
    spread, speed, joint = rng.uniform(0.5, 3.0, n), rng.uniform(0.0, 500.0, n), rng.integers(0, joints, n)
    error = np.abs(rng.normal(0, 1, n)) * (1 + span) ** 0.6 * (1 + level) ** 0.3
    args = (error, spread, span, level, speed, joint, np.ones(n), joints)
    fitted = fit_base(*args, with_speed=True, per_joint=True, span_and_noise=True)
    assert fitted["span_exponent"] == pytest.approx(0.6, abs=0.05)
    assert fitted["noise_exponent"] == pytest.approx(0.3, abs=0.05)
    assert "span_exponent" not in fit_base(*args, with_speed=True, per_joint=True)  # the bins take span over

    def calibrated(terms):
        base = UncertaintyCalibration(span_edges=[1], noise_edges=[0.0], factors=[[1.0]], **terms)
        factors = fit_factors(error / base.base(spread, speed, joint, span, level), span, level, np.ones(n), [1, 20],
                              [0.0], 0.9, 30)
        return base.model_copy(update={"span_edges": [1, 20], "factors": factors}).radius(spread, span, level, speed, joint)

    with_terms, without = calibrated(fitted), calibrated(fit_base(*args, with_speed=True, per_joint=True))
    assert (error <= with_terms).mean() == pytest.approx(0.9, abs=0.01)
    assert spearmanr(with_terms, error)[0] > spearmanr(without, error)[0] + 0.05


def test_lengthening_the_span_by_the_frames_missing_share_covers_whole_frame_gaps_as_well_as_lone_joints():
    rng = np.random.default_rng(3)
    n = 30000
    span, level = rng.integers(1, 30, n).astype(float), np.full(n, 3.0)
    share = np.where(rng.random(n) < 0.5, 0.05, 1.0)  # a joint missing alone, or with its whole frame
    error = np.abs(rng.normal(0, 1, n)) * (1 + span * (1 + share))

    def coverage_by_share(weight):
        lookup = UncertaintyCalibration(span_edges=[1], noise_edges=[0.0], factors=[[1.0]], frame_share_weight=weight)
        effective = lookup.effective_span(span, share)
        edges = [1, 3, 6, 12, 24]
        factors = fit_factors(error, effective, level, np.ones(n), edges, [0.0], 0.9, 30)
        inside = error <= lookup.model_copy(update={"span_edges": edges, "factors": factors}).radius(
            np.zeros(n), span, level, missing_share=share)  # a base of 0 + 1 mm: the bins alone
        return [inside[share == s].mean() for s in (0.05, 1.0)]

    alone, whole_frame = coverage_by_share(0.0)
    assert whole_frame < 0.86 and alone > 0.94  # one factor for both: too narrow for whole frames
    for covered in coverage_by_share(1.0):
        assert covered == pytest.approx(0.9, abs=0.02)


def test_a_calibrated_repairer_reports_the_radius(shipped, occluded):
    clean, mask = occluded
    calibration = UncertaintyCalibration(span_edges=[1, 10], noise_edges=[0.0, 10.0], factors=[[2.0, 3.0], [4.0, 5.0]])
    calibrated = _with(shipped, uncertainty=calibration)
    result = calibrated.repair(clean, mask, seed=0)
    spread = calibrated.without("calibrated-uncertainty").repair(clean, mask, seed=0).uncertainty
    np.testing.assert_array_equal(result.positions, shipped.repair(clean, mask, seed=0).positions)
    assert (result.uncertainty[mask] == 0).all()
    long_gap = np.zeros_like(mask)
    long_gap[20:40, 10:16] = True  # inside the 30-frame gap: span 31, the second span bin
    np.testing.assert_allclose(result.uncertainty[long_gap], 3.0 * (spread[long_gap] + 1.0), rtol=1e-5)
    # Six or seven of the 25 joints are missing in those frames: span 31 x (1 + 2 x 6/25 or 7/25) is past 40.
    by_share = calibration.model_copy(update={"span_edges": [1, 10, 40], "factors": [[2.0, 3.0, 7.0], [4.0, 5.0, 6.0]],
                                              "frame_share_weight": 2.0})
    lengthened = _with(shipped, uncertainty=by_share).repair(clean, mask, seed=0).uncertainty
    np.testing.assert_allclose(lengthened[long_gap], 7.0 * (spread[long_gap] + 1.0), rtol=1e-5)


def test_bench_ablate_prints_a_row_per_step(shipped, data_root, tmp_path):
    out = tmp_path / "ablate.json"
    result = CliRunner().invoke(app, ["bench", "--task", "repair", "--quick", "--ablate", "--corruption", "structured-leg",
                                      "--rate", "25", "--data", str(data_root), "--json", str(out)])
    assert result.exit_code == 0, result.output
    records = json.loads(out.read_text())
    rade = {r["method"]: r["value"] for r in records if r["metric"] == "r-ADE" and r["kind"] == "deployable"}
    assert {f"repairer without {step}" for step in shipped.active_steps()} <= set(rade)
    assert rade["repairer"] < rade["repairer without rigid-guess"]  # the model was trained from that guess
    assert any(r["metric"] == "within uncertainty" for r in records)


def test_a_denoised_repair_is_smoothed_in_time_and_kept_observations_are_not(shipped, occluded, rng):
    from posefix.metrics import acceleration_error

    clean, mask = occluded
    noisy = np.where(mask[..., None], clean + rng.normal(0.0, 30.0, clean.shape).astype(np.float32), np.nan)
    plain = shipped.without("temporal-smoothing")
    assert "temporal-smoothing" in shipped.active_steps() and "temporal-smoothing" not in plain.active_steps()
    smoothed, rough = (m.repair(noisy, mask, seed=0, denoise=True).positions for m in (shipped, plain))
    assert acceleration_error(smoothed, clean) < 0.6 * acceleration_error(rough, clean)
    # Mostly the jitter goes: the positions move little (8.7 vs 8.6 mm a coordinate measured on this walk).
    assert np.abs(smoothed - clean).mean() < 1.05 * np.abs(rough - clean).mean()
    # Without denoise the noisy observations are kept as given, and nothing beside them is smoothed.
    np.testing.assert_array_equal(shipped.repair(noisy, mask, seed=0).positions, plain.repair(noisy, mask, seed=0).positions)


def test_pipeline_bench_ablate_forecasts_from_each_ablated_repair(shipped, data_root, tmp_path):
    out = tmp_path / "pipeline.json"
    result = CliRunner().invoke(app, ["bench", "--task", "pipeline", "--quick", "--ablate", "--corruption", "leg-arm",
                                      "--predictor", "mlp", "--refiner", "none", "--data", str(data_root),
                                      "--json", str(out)])
    assert result.exit_code == 0, result.output
    records = [r for r in json.loads(out.read_text()) if r["metric"] == "80 ms" and r["corruption"] == "leg-arm"]
    mpjpe = {r["method"]: r["value"] for r in records}
    assert {f"repairer without {step} + mlp" for step in shipped.active_steps()} <= set(mpjpe)
    # Without the span's scale the gaps' corrections are far off, and so is the last frame a forecast starts from.
    assert mpjpe["repairer + mlp"] < 0.95 * mpjpe["repairer without span-scaling + mlp"]
