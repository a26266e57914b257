"""Training runs a few real steps on the train split; data-parallel runs keep weights identical."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

from posefix.errors import PosefixInputError
from posefix.models import Repairer
from posefix.train.repairer import TrainConfig, train_repairer

TINY = dict(iterations=4, batch_size=4, width=16, depth=1, heads=2, network="frames", stride=50, phases=[0.0],
            checkpoint_every=2, log_every=2, threads=1)


def test_training_writes_checkpoints_a_loadable_model_and_resumes(tmp_path, data_root):
    config = TrainConfig(data=str(data_root), out=str(tmp_path / "run"), end_weight=2.0, edge_decay=0.8, rigid_guess=True,
                         min_step=45, **TINY)
    final = train_repairer(config, progress=False)
    model = Repairer.from_pretrained(final)
    assert model.config.training["iterations"] == 4 and model.config.network.width == 16
    assert model.config.training["end_weight"] == 2.0 and model.config.training["min_step"] == 45
    assert model.config.edge_decay == 0.8  # the first guess it was trained on is the one it repairs with
    assert model.config.rigid_guess and model.config.rigid is not None
    assert (tmp_path / "run" / "checkpoint.safetensors").is_file()
    log = (tmp_path / "run" / "train.log").read_text().splitlines()
    assert len(log) == 2 and '"loss"' in log[0]
    longer = config.model_copy(update={"iterations": 6})
    train_repairer(longer, resume=True, progress=False)
    log = (tmp_path / "run" / "train.log").read_text().splitlines()
    assert len(log) == 3  # steps 5-6 only: the first four were not run again


@pytest.mark.skipif(sys.platform == "win32", reason="torchrun with gloo")
def test_two_gloo_processes_end_with_identical_weights(tmp_path, data_root):
    out = tmp_path / "ddp"
    command = [
        sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port", "29533",
        "-m", "posefix.cli", "train", "repairer", "--data", str(data_root), "--out", str(out),
        "--iterations", "3", "--batch-size", "4", "--width", "16", "--depth", "1", "--network", "mixer",
        "--stride", "50", "--phase", "0.0", "--threads", "1",
    ]
    env = {**os.environ, "POSEFIX_BACKEND": "gloo", "OMP_NUM_THREADS": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    digests = [(out / f"rank{r}.sha256").read_text() for r in (0, 1)]
    assert digests[0] == digests[1]
    assert Repairer.from_pretrained(out / "final").config.training["processes"] == 2


def test_balanced_weights_make_every_action_equally_likely():
    from posefix.train.windows import balanced_weights

    weights = balanced_weights(np.array(["walking", "walking", "walking", "jumping"]))
    assert weights == pytest.approx([1 / 6, 1 / 6, 1 / 6, 1 / 2])


def test_end_weight_counts_the_last_frames_more_and_halves_per_frame():
    from posefix.train.repairer import frame_weights

    assert frame_weights(50, 0.0).tolist() == [1.0] * 50
    assert frame_weights(5, 4.0).tolist() == [1.25, 1.5, 2.0, 3.0, 5.0]
    with pytest.raises(ValueError, match="end_weight"):
        TrainConfig(end_weight=-1.0)
    with pytest.raises(ValueError, match="edge_decay"):
        TrainConfig(edge_decay=1.5)
    with pytest.raises(ValueError, match="min_step"):
        TrainConfig(min_step=50)  # the schedule has 50 steps, 0-49


def test_rigid_training_guesses_sit_on_the_lengths_except_in_noisy_windows(data_root):
    from posefix.rigid import find_rigid_lengths
    from posefix.train.windows import repair_batch, training_windows

    windows = training_windows(data_root, stride=50, phases=[0.0])[:64]
    rigid = find_rigid_lengths(windows)
    plain = repair_batch(windows, np.random.default_rng(3), "cmu25", edge_decay=0.8)
    onto = repair_batch(windows, np.random.default_rng(3), "cmu25", edge_decay=0.8, rigid=rigid)
    noisy = ((plain.confidence < 1) & plain.mask).any(axis=(1, 2))
    assert noisy.any() and (~noisy).any()
    np.testing.assert_array_equal(onto.guess[noisy], plain.guess[noisy])
    a, b = rigid.pair_index.T

    def bone_error(guess):  # mm off the training lengths, over pairs with a missing end in clean windows
        off = np.abs(np.linalg.norm(guess[..., b, :] - guess[..., a, :], axis=-1) - rigid.reference_lengths)
        return off[~noisy][~(plain.mask[..., a] & plain.mask[..., b])[~noisy]].mean()

    assert bone_error(onto.guess) < 0.25 * bone_error(plain.guess)


def test_min_step_trains_only_on_the_noisiest_steps(data_root):
    import torch

    from posefix.train.repairer import loss_on_batch
    from posefix.train.windows import repair_batch, training_windows

    model = Repairer.from_pretrained("cmu25")
    batch = repair_batch(training_windows(data_root, stride=50, phases=[0.0])[:256], np.random.default_rng(0), "cmu25")
    drawn = []

    def recording_network(inputs, t):  # outputs v = 0 and remembers the steps it was called at
        drawn.append(t)
        return torch.zeros(inputs.shape[:-1] + (3,))

    for min_step in (0, 45):
        drawn.clear()
        loss = loss_on_batch(model, recording_network, batch, model.schedule, torch.Generator().manual_seed(0), "cpu",
                             min_step=min_step)
        steps = torch.cat(drawn)
        assert torch.isfinite(loss) and steps.max() <= 49
        assert steps.min() == min_step  # 256 draws reach the lowest step allowed, never below it


def test_velocity_weight_adds_the_error_of_the_last_frames_velocity_only(data_root):
    import torch

    from posefix.train.repairer import loss_on_batch
    from posefix.train.windows import repair_batch, training_windows

    model = Repairer.from_pretrained("cmu25")
    batch = repair_batch(training_windows(data_root, stride=50, phases=[0.0])[:64], np.random.default_rng(0), "cmu25",
                         patterns=("leg-arm",))
    scale = model.residual_scale(batch.mask, batch.confidence)
    target = torch.from_numpy(batch.clean - batch.guess) / scale

    def loss(error_mm, velocity_weight):  # a network whose clean estimate is off by error_mm
        def network(inputs, t):
            a, s = (v.view(-1, 1, 1, 1) for v in model.schedule.signal_and_noise(t))
            return (a * inputs[..., :3] - (target + error_mm / scale)) / s

        return float(loss_on_batch(model, network, batch, model.schedule, torch.Generator().manual_seed(0), "cpu",
                                   min_step=49, velocity_weight=velocity_weight))

    hidden_at_end = torch.from_numpy(~batch.mask[:, -1] & ~batch.mask[:, -2])
    steady = 2.0 * hidden_at_end[:, None, :, None].expand(target.shape).float()  # 2 mm in every frame: velocity exact
    assert hidden_at_end.any()
    assert loss(steady, 1.0) == pytest.approx(loss(steady, 0.0), rel=1e-6)
    jump = torch.zeros(target.shape)
    jump[:, -1] = 2.0  # 2 mm in the last frame only, where only the missing joints are repaired
    either = torch.from_numpy(~(batch.mask[:, -1] & batch.mask[:, -2]))
    ends = torch.maximum(scale[:, -1, :, 0], scale[:, -2, :, 0])
    moved = torch.from_numpy(~batch.mask[:, -1])
    expected = float(((2.0 / ends) ** 2 * moved)[either].mean())
    assert 0 < expected < float(((2.0 / ends) ** 2)[either].mean())  # exact last-frame joints keep their value
    assert loss(jump, 0.5) - loss(jump, 0.0) == pytest.approx(0.5 * expected, rel=1e-4)


def test_training_draws_only_the_chosen_patterns_and_rejects_unknown_ones(data_root):
    from posefix import skeletons
    from posefix.train.windows import occluded_limbs, repair_batch, training_windows

    windows = training_windows(data_root, stride=50, phases=[0.0])[:64]
    batch = repair_batch(windows, np.random.default_rng(0), "cmu25", patterns=("leg-arm",))
    skeleton = skeletons.get("cmu25")
    limbs = skeleton.limb("left_arm") + skeleton.limb("right_leg")
    others = np.setdiff1d(np.arange(windows.shape[2]), limbs)
    assert batch.mask[..., others].all() and (batch.confidence[batch.mask] == 1).all()  # nothing else hidden, no noise
    assert 0.3 < 1 - batch.mask[..., limbs].mean() < 0.5  # leg-arm hides each of those joints with probability 0.4
    assert TrainConfig(patterns=["leg-arm", "random-joints"]).patterns == ("leg-arm", "random-joints")
    with pytest.raises(ValueError, match="unknown training corruption 'leg'"):
        TrainConfig(patterns=["leg"])
    with pytest.raises(ValueError, match="no training corruption given"):
        TrainConfig(patterns=[])
    assert occluded_limbs(["structured-leg", "leg-arm", "random-joints"]) == ["right_leg", "left_arm"]
    assert occluded_limbs(["random-joints", "missing-frames"]) is None


def test_speed_augmentation_plays_the_same_motion_faster(data_root):
    from posefix.train.windows import training_windows

    plain = training_windows(data_root, length=50, stride=50, phases=[0.0])
    both = training_windows(data_root, length=50, stride=50, phases=[0.0], speeds=[1.0, 2.0])
    np.testing.assert_array_equal(both[:len(plain)], plain)
    double = both[len(plain):]
    assert 0.3 < len(double) / len(plain) < 0.55  # half as many frames: at most about half as many whole windows
    # Frame k at double speed is frame 2k of the original: the first windows of the first file line up.
    first = training_windows(data_root, length=100, stride=1000, phases=[0.0])[0]
    np.testing.assert_allclose(double[0], first[::2], atol=1e-3)
    with pytest.raises(ValueError, match="speeds"):
        TrainConfig(speeds=[0.0])
    with pytest.raises(ValueError, match="speeds"):
        TrainConfig(speeds=[])


def test_held_out_files_are_left_out_of_the_training_windows(data_root):
    from posefix.io.dataset import load_split, windows
    from posefix.train.windows import training_windows

    everything = training_windows(data_root, length=50, stride=50, phases=[0.0])
    kept = training_windows(data_root, length=50, stride=50, phases=[0.0], held_out=["walking/walking_5"])
    walking_5 = [seq for name, seq in load_split(data_root, "train") if name == "walking/walking_5"]
    held = windows(walking_5, 50, 50)
    assert len(held) > 0 and len(kept) == len(everything) - len(held)
    assert not any(np.array_equal(held[0], w) for w in kept)
    with pytest.raises(PosefixInputError, match="walking/walking_99"):
        training_windows(data_root, length=50, stride=50, phases=[0.0], held_out=["walking/walking_99"])


def test_a_fine_tune_can_add_layers_but_not_remove_them(tmp_path, data_root):
    source = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "a"), **{**TINY, "depth": 2}), progress=False)
    grown = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "b"), init=str(source),
                                       **{**TINY, "depth": 3}), progress=False)
    assert Repairer.from_pretrained(grown).config.network.depth == 3
    kept = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "c"), init=str(source),
                                      **{**TINY, "depth": None}), progress=False)
    assert Repairer.from_pretrained(kept).config.network.depth == 2  # no --depth: the source's
    with pytest.raises(ValueError, match="grown from trained weights, not cut"):
        train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "d"), init=str(source), **TINY), progress=False)


def test_fine_tuning_keeps_the_source_scales_when_the_patterns_change(tmp_path, data_root):
    source = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "a"), **TINY), progress=False)
    tuned = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "b"), init=str(source), seed=1,
                                       patterns=["leg-arm"], **TINY), progress=False)
    assert Repairer.from_pretrained(tuned).config.normalisation == Repairer.from_pretrained(source).config.normalisation
    assert Repairer.from_pretrained(tuned).config.training["patterns"] == ["leg-arm"]
    assert Repairer.from_pretrained(tuned).config.occluded_limbs == ["left_arm", "right_leg"]  # where leg-arm hides joints
    fresh = train_repairer(TrainConfig(data=str(data_root), out=str(tmp_path / "c"), patterns=["leg-arm"], **TINY),
                           progress=False)
    assert Repairer.from_pretrained(fresh).config.normalisation != Repairer.from_pretrained(source).config.normalisation


def _constant_velocity_windows(rng, count, frames):
    """Synthetic cmu25 windows in which every joint moves at its own constant velocity."""
    start = rng.normal(0, 300, (count, 1, 25, 3))
    velocity = rng.normal(0, 10, (count, 1, 25, 3))
    return (start + velocity * np.arange(frames)[None, :, None, None]).astype(np.float32)


@pytest.mark.parametrize("options", [{}, {"velocity_weight": 1.0, "horizon_power": 1.0, "ema": 0.9, "time_reversed": True}])
def test_forecaster_training_learns_to_continue_constant_velocity(options):
    from posefix.models.forecaster import ForecasterConfig, train_forecaster

    rng = np.random.default_rng(0)
    windows = _constant_velocity_windows(rng, 256, 79)  # longer than 75: each is read at 5 starts
    model = train_forecaster(windows, ForecasterConfig(width=64, depth=1), iterations=300, lr=3e-3, **options)
    test = torch.from_numpy(_constant_velocity_windows(rng, 32, 75))
    forecast = model.predict(test[:, :50], 25)
    error = torch.linalg.norm(forecast - test[:, 50:], dim=-1).mean()
    holding = torch.linalg.norm(test[:, 49:50] - test[:, 50:], dim=-1).mean()  # zero velocity, the untrained network
    assert error < 0.5 * holding, (float(error), float(holding))


def test_a_forecaster_reading_the_poses_starts_as_zero_velocity_learns_and_keeps_the_setting(tmp_path):
    from posefix.models.forecaster import ForecasterConfig, MLPForecaster, train_forecaster

    rng = np.random.default_rng(0)
    config = ForecasterConfig(width=64, depth=1, pose_input=True)
    test = torch.from_numpy(_constant_velocity_windows(rng, 32, 75))
    untrained = MLPForecaster(config).predict(test[:, :50], 25)
    assert torch.equal(untrained, test[:, 49:50].expand(-1, 25, -1, -1))
    model = train_forecaster(_constant_velocity_windows(rng, 256, 79), config, iterations=300, lr=3e-3)
    error = torch.linalg.norm(model.predict(test[:, :50], 25) - test[:, 50:], dim=-1).mean()
    holding = torch.linalg.norm(untrained - test[:, 50:], dim=-1).mean()
    assert error < 0.5 * holding, (float(error), float(holding))
    loaded = MLPForecaster.from_pretrained(model.save_pretrained(tmp_path / "m"))
    assert loaded.config.pose_input
    torch.testing.assert_close(loaded.predict(test[:, :50], 25), model.predict(test[:, :50], 25), atol=1.0, rtol=0)  # half-precision weights


def test_forecaster_training_refuses_windows_shorter_than_observed_and_future():
    from posefix.models.forecaster import ForecasterConfig, train_forecaster

    windows = _constant_velocity_windows(np.random.default_rng(0), 8, 60)
    with pytest.raises(ValueError, match="shorter than 75"):
        train_forecaster(windows, ForecasterConfig(width=8, depth=1), iterations=1)


def test_forecaster_training_keeps_the_weights_that_score_best_on_validation():
    from posefix.models.forecaster import ForecasterConfig, train_forecaster, validation_error

    rng = np.random.default_rng(0)
    windows, held = _constant_velocity_windows(rng, 256, 75), _constant_velocity_windows(rng, 64, 75)
    checks = []
    model = train_forecaster(windows, ForecasterConfig(width=64, depth=1), iterations=250, lr=3e-3, validation=held,
                             check_every=100, on_check=lambda step, error: checks.append((step, error)))
    assert [step for step, _ in checks] == [100, 200, 250]  # every 100 steps and at the end
    assert validation_error(model, held) == pytest.approx(min(error for _, error in checks), rel=1e-5)
    untrained = validation_error(train_forecaster(windows, ForecasterConfig(width=64, depth=1), iterations=1), held)
    assert min(error for _, error in checks) < 0.5 * untrained


def test_a_forecaster_of_fewer_future_frames_is_scored_on_the_whole_validation_horizon():
    from posefix.models.forecaster import ForecasterConfig, train_forecaster, validation_error

    rng = np.random.default_rng(0)
    windows, held = _constant_velocity_windows(rng, 256, 60), _constant_velocity_windows(rng, 64, 75)
    model = train_forecaster(windows, ForecasterConfig(width=64, depth=1, future=10), iterations=250, lr=3e-3)
    observed, future = torch.from_numpy(held[:, :50]), torch.from_numpy(held[:, 50:])
    forecast = model.predict(observed, 25)  # 10 + 10 + 5 frames, fed back
    assert forecast.shape == future.shape
    per_joint = torch.linalg.norm(forecast - future, dim=-1).mean(dim=(1, 2)).mean()
    assert validation_error(model, held) == pytest.approx(float(per_joint), rel=1e-5)
    assert validation_error(model, held) < 0.5 * validation_error(model.__class__(model.config), held)


def test_a_mirror_averaged_forecaster_forecasts_the_mirror_image_of_a_mirrored_observation(data_root):
    from dataclasses import replace

    from posefix import skeletons
    from posefix.bench.forecast import run_forecast_bench
    from posefix.bench.protocols import p1_windows
    from posefix.models.forecaster import ForecasterConfig, MLPForecaster, train_forecaster

    rng = np.random.default_rng(0)
    plain = train_forecaster(_constant_velocity_windows(rng, 64, 75), ForecasterConfig(width=16, depth=1), iterations=20, lr=3e-3)
    averaged = MLPForecaster(plain.config.model_copy(update={"mirror_average": True}), plain.network)
    assert averaged.active_steps() == ["mirror-average"] and plain.active_steps() == []

    def mirrored(x):
        return torch.from_numpy(skeletons.get("cmu25").mirror(x.numpy()))

    observed = torch.from_numpy(_constant_velocity_windows(rng, 4, 50)) + torch.randn(4, 50, 25, 3) * 20
    both = 0.5 * (plain.predict(observed, 25) + mirrored(plain.predict(mirrored(observed), 25)))
    assert torch.allclose(averaged.predict(observed, 25), both, atol=1e-3)
    assert torch.allclose(averaged.predict(mirrored(observed), 25), mirrored(averaged.predict(observed, 25)), atol=1e-3)
    assert not torch.allclose(plain.predict(mirrored(observed), 25), mirrored(plain.predict(observed, 25)), atol=1e-1)
    assert torch.equal(averaged.without("mirror-average").predict(observed, 40), plain.predict(observed, 40))
    with pytest.raises(PosefixInputError, match="mirror-average"):
        averaged.without("rigid-projection")

    # The benchmark's ablation shows what the step buys: the row without it is the plain network's.
    full = p1_windows(data_root, task="forecast", quick=True)
    windows = replace(full, windows=full.windows[:4])
    rows = {r.method: r.value for r in run_forecast_bench(windows, {"mlp": averaged}, {}, patterns=[], ablate=True)
            if r.metric == "1000 ms"}
    alone = {r.method: r.value for r in run_forecast_bench(windows, {"mlp": plain}, {}, patterns=[]) if r.metric == "1000 ms"}
    assert rows["mlp without mirror-average"] == pytest.approx(alone["mlp"], rel=1e-6)
    assert rows["mlp"] != pytest.approx(alone["mlp"], rel=1e-6)


def test_bfloat16_training_computes_the_float32_loss_and_keeps_float32_weights(tmp_path, data_root, monkeypatch):
    from posefix.diffusion import CosineSchedule
    from posefix.train.repairer import loss_on_batch
    from posefix.train.windows import repair_batch, training_windows

    monkeypatch.setattr("posefix.train.loop.native_bfloat16", lambda device_type: True)
    config = TrainConfig(data=str(data_root), out=str(tmp_path / "run"), precision="bfloat16", **TINY)
    model = Repairer.from_pretrained(train_repairer(config, progress=False))
    assert model.config.training["precision"] == "bfloat16"
    assert all(p.dtype == torch.float32 for p in model.network.parameters())
    windows = training_windows(data_root, stride=50, phases=[0.0])[:16]
    batch = repair_batch(windows, np.random.default_rng(0), "cmu25")
    schedule = CosineSchedule(50)
    losses = []
    for half in (False, True):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=half):
            losses.append(float(loss_on_batch(model, model.network, batch, schedule, torch.Generator().manual_seed(0), "cpu").detach()))
    assert losses[1] == pytest.approx(losses[0], rel=0.02)
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="float16")


@pytest.mark.parametrize("native", [True, False])
def test_bfloat16_runs_only_where_the_hardware_has_it_and_the_record_says_what_ran(tmp_path, data_root, monkeypatch, native):
    from posefix.train.loop import LoopConfig, fit

    monkeypatch.setattr("posefix.train.loop.native_bfloat16", lambda device_type: native)
    network = torch.nn.Linear(3, 1)
    autocast_seen = []

    def loss_fn(model, rng, generator):
        autocast_seen.append(torch.is_autocast_enabled("cpu"))
        return model(torch.ones(2, 3)).pow(2).mean()

    settings = LoopConfig(out=str(tmp_path / "loop"), iterations=2, warmup=1, precision="bfloat16", log_every=1)
    if native:
        fit(network, loss_fn, settings, tmp_path / "loop", progress=False)
    else:
        with pytest.warns(UserWarning, match="training in float32"):
            fit(network, loss_fn, settings, tmp_path / "loop", progress=False)
    assert autocast_seen == [native, native]

    config = TrainConfig(data=str(data_root), out=str(tmp_path / "run"), precision="bfloat16", **TINY)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = Repairer.from_pretrained(train_repairer(config, progress=False))
    recorded = {k: v for k, v in model.config.training.items() if k.startswith("precision")}
    assert recorded == ({"precision": "bfloat16"} if native else {"precision": "float32", "precision_requested": "bfloat16"})


def test_forecaster_speeds_add_the_motion_played_at_other_paces_and_the_mirror_average_is_kept(tmp_path, data_root, monkeypatch):
    import posefix.train.forecaster as trainer
    from posefix.models.forecaster import MLPForecaster

    sizes = []
    original = trainer.train_forecaster
    monkeypatch.setattr(trainer, "train_forecaster", lambda windows, *a, **k: sizes.append(len(windows)) or original(windows, *a, **k))
    base = dict(data=str(data_root), iterations=2, batch_size=4, width=8, depth=1, stride=50, phases=[0.0])
    plain = trainer.run(trainer.TrainForecasterConfig(out=str(tmp_path / "a"), **base), progress=False)
    faster = trainer.run(trainer.TrainForecasterConfig(out=str(tmp_path / "b"), speeds=[1.0, 2.0], mirror_average=True, **base),
                         progress=False)
    assert "speeds" not in MLPForecaster.from_pretrained(plain).config.training
    assert not MLPForecaster.from_pretrained(plain).config.mirror_average
    assert MLPForecaster.from_pretrained(faster).config.training["speeds"] == [1.0, 2.0]
    assert MLPForecaster.from_pretrained(faster).config.mirror_average  # an inference setting the model keeps
    assert sizes[0] < sizes[1] < 1.6 * sizes[0]  # twice as fast: about half as many windows again


def test_forecaster_held_out_files_are_left_out_and_choose_the_step(tmp_path, data_root):
    from posefix.models.forecaster import MLPForecaster
    from posefix.train.forecaster import TrainForecasterConfig, run

    for name in ("jumping/jumping_1", "soccer/soccer_1"):
        link = tmp_path / "data" / "train" / f"{name}.txt"
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to((data_root / "train" / f"{name}.txt").resolve())
    config = TrainForecasterConfig(data=str(tmp_path / "data"), out=str(tmp_path / "run"), iterations=4, batch_size=8,
                                   width=16, depth=1, stride=25, phases=[0.0], check_every=2,
                                   held_out=["soccer/soccer_1"])
    training = MLPForecaster.from_pretrained(run(config, progress=False)).config.training
    assert training["held_out"] == ["soccer/soccer_1"]
    assert "the 1 train-split files held out of training" in training["step_choice"]["how"]
    assert [c["step"] for c in training["step_choice"]["checks"]] == [2, 4]
    with pytest.raises(PosefixInputError, match="not in the train split"):
        run(config.model_copy(update={"held_out": ["walking/walking_99"], "out": str(tmp_path / "other")}), progress=False)
