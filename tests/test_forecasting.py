"""TCD and the Refiner: samplers that start part-way, training a few real steps, the public API, bad input."""

import numpy as np
import pytest
import torch

from posefix import Pipeline
from posefix.adapters import ZeroVelocity
from posefix.diffusion import CosineSchedule, DDIMSampler, DDPMSampler
from posefix.errors import PosefixInputError
from posefix.models import TCD, Refiner
from posefix.train.forecasts import FAMILY, draw_forecasts
from posefix.train.refiner import TrainRefinerConfig, train_refiner
from posefix.train.tcd import TrainTCDConfig, train_tcd

TINY = dict(iterations=3, batch_size=4, stride=50, phases=[0.0], checkpoint_every=3, log_every=1, threads=1)


@pytest.fixture(scope="module")
def tiny_refiner(tmp_path_factory, data_root):
    out = tmp_path_factory.mktemp("refiner")
    config = TrainRefinerConfig(data=str(data_root), out=str(out), forecasts=["zero-velocity", "perturbed-truth"],
                                strengths=[0.3, 1.0], strength_windows=4, **TINY)
    return train_refiner(config, progress=False)


@pytest.fixture(scope="module")
def tiny_tcd_folder(tmp_path_factory, data_root):
    out = tmp_path_factory.mktemp("tcd")
    config = TrainTCDConfig(data=str(data_root), out=str(out), short_iterations=2, long_iterations=2, batch_size=4, stride=50,
                            phases=[0.0], threads=1)
    return train_tcd(config, progress=False)


@pytest.fixture(scope="module")
def tiny_tcd(tiny_tcd_folder):
    return TCD.from_pretrained(tiny_tcd_folder)


@pytest.fixture(scope="module")
def windows(data_root):
    from posefix.bench.protocols import p1_windows

    return p1_windows(data_root, task="forecast", quick=True).windows[:3]


def test_samplers_can_start_part_way():
    schedule = CosineSchedule(50)
    assert DDIMSampler(schedule, 5, start=20).timesteps() == [20, 15, 10, 5, 0]
    assert DDIMSampler(schedule, 5).timesteps()[0] == 49
    seen = []
    DDPMSampler(schedule, start=3).sample(lambda x, t: seen.append(int(t[0])) or x, torch.zeros(1, 2))
    assert seen == [3, 2, 1, 0]
    with pytest.raises(ValueError, match="start"):
        DDIMSampler(schedule, 5, start=50)


def test_forecast_family_sources_behave_as_named(windows):
    rng = np.random.default_rng(0)
    obs, future = windows[:, :50], windows[:, 50:]
    assert np.array_equal(FAMILY["zero-velocity"](obs, future, rng), np.repeat(obs[:, -1:], 25, axis=1))
    velocity = obs[:, -1] - obs[:, -2]
    np.testing.assert_allclose(FAMILY["constant-velocity"](obs, future, rng)[:, 2], obs[:, -1] + 3 * velocity, atol=1e-3)
    short = FAMILY["short-term"](obs, future, rng)
    assert np.array_equal(short[:, 5:], np.repeat(short[:, 4:5], 20, axis=1))  # held after the 5 frames
    warped = FAMILY["time-warped-truth"](obs, future, rng)
    assert warped.shape == future.shape and np.isfinite(warped).all()
    mixed = draw_forecasts(obs, future, rng, {k: FAMILY[k] for k in ("zero-velocity", "perturbed-truth")})
    assert mixed.shape == future.shape


def test_refiner_trains_loads_and_refines(tiny_refiner, windows):
    refiner = Refiner.from_pretrained(tiny_refiner)
    assert refiner.config.forecasts == ["zero-velocity", "perturbed-truth"]
    assert refiner.config.training["iterations"] == 3
    # The default strength is the better of the two tried on train windows.
    search = refiner.config.training["strength_search"]["mean_error_mm_on_train_windows"]
    assert refiner.config.default_strength == float(min(search, key=search.get))
    scale = refiner.config.normalisation.residual_scale_by_horizon
    assert len(scale) == 25 and scale == sorted(scale) and scale[-1] > 5 * scale[0]
    obs, future = windows[:, :50], windows[:, 50:]
    forecast = np.repeat(obs[:, -1:], 25, axis=1)
    out = refiner.refine(obs, forecast, samples=3, seed=1)
    assert out.positions.shape == forecast.shape and out.samples.shape == (3,) + forecast.shape
    np.testing.assert_allclose(out.positions, out.samples.mean(axis=0), atol=1e-3)
    again = refiner.refine(obs, forecast, samples=3, seed=1)
    assert np.array_equal(out.positions, again.positions)
    # A weak strength stays near the forecast; full strength moves further from it.
    weak = refiner.refine(obs, forecast, strength=0.05, seed=1).positions
    strong = refiner.refine(obs, forecast, strength=1.0, seed=1).positions
    assert np.abs(weak - forecast).mean() < np.abs(strong - forecast).mean()
    # Longer horizons are refined a chunk at a time; one sequence without a batch axis works too.
    long = refiner.refine(obs[0], np.repeat(obs[0, -1:], 30, axis=0), seed=0)
    assert long.positions.shape == (30, 25, 3)


def test_refiner_is_the_post_stage_of_a_pipeline(tiny_refiner, windows):
    pipe = Pipeline(predictor=ZeroVelocity(), post=Refiner.from_pretrained(tiny_refiner))
    out = pipe(windows[0, :50], horizon=25)
    assert out.refined.shape == (25, 25, 3) and out.final is out.refined
    assert set(out.timings) == {"predictor", "post"}


def test_a_horizon_blend_keeps_its_share_of_the_correction_at_each_future_frame(tiny_refiner, windows):
    refiner = Refiner.from_pretrained(tiny_refiner)
    obs, forecast = windows[:, :50], np.repeat(windows[:, 49:50], 25, axis=1)
    shares = np.linspace(0.0, 1.0, 25)
    blended = Refiner(refiner.config.model_copy(update={"horizon_blend": shares.tolist()}), refiner.network)
    full = refiner.refine(obs, forecast, seed=3)
    out = blended.refine(obs, forecast, seed=3)
    expected = forecast + shares[None, :, None, None] * (full.positions - forecast)
    np.testing.assert_allclose(out.positions, expected, atol=1e-2)
    np.testing.assert_allclose(out.samples.mean(axis=0), out.positions, atol=1e-3)
    np.testing.assert_allclose(out.positions[:, 0], forecast[:, 0], atol=1e-3)  # share 0: the forecast itself
    np.testing.assert_allclose(blended.without("horizon-blend").refine(obs, forecast, seed=3).positions, full.positions, atol=1e-3)
    with pytest.raises(ValueError, match="25 shares"):
        type(refiner.config).model_validate({**refiner.config.model_dump(), "horizon_blend": [0.5] * 3})
    with pytest.raises(PosefixInputError, match="unknown inference step"):
        refiner.without("rigid-projection")


def test_a_copy_without_a_fitted_step_reuses_the_draw_of_the_model_it_came_from(tiny_refiner, windows, monkeypatch):
    refiner = Refiner.from_pretrained(tiny_refiner)
    obs, forecast = windows[:, :50], np.repeat(windows[:, 49:50], 50, axis=1)
    blended = Refiner(refiner.config.model_copy(update={"horizon_blend": np.linspace(0.0, 1.0, 25).tolist()}), refiner.network)
    # What the copy draws on its own: from a model that has refined nothing yet.
    expected = {h: Refiner(blended.config, blended.network).without("horizon-blend").refine(obs, forecast[:, :h], seed=3)
                for h in (25, 50)}
    calls = []
    sample = Refiner._sample
    monkeypatch.setattr(Refiner, "_sample", lambda self, *a: calls.append(1) or sample(self, *a))
    blended.refine(obs, forecast[:, :25], seed=3)
    reused = blended.without("horizon-blend").refine(obs, forecast[:, :25], seed=3)
    assert len(calls) == 1  # the network ran once for both
    np.testing.assert_array_equal(reused.samples, expected[25].samples)
    # Over two chunks only the last draw is kept, and the second chunk reads a context the blend changed: the copy
    # draws both anew, as a fresh one would.
    blended.refine(obs, forecast, seed=3)
    np.testing.assert_array_equal(blended.without("horizon-blend").refine(obs, forecast, seed=3).samples, expected[50].samples)
    assert len(calls) == 1 + 2 + 2
    # Another seed draws anew, and so does the model itself, whose weights may have changed in between.
    blended.without("horizon-blend").refine(obs, forecast[:, :25], seed=4)
    blended.refine(obs, forecast[:, :25], seed=4)
    assert len(calls) == 5 + 1 + 1


def test_a_tcd_gate_moves_a_forecast_the_refiner_corrects_most_to_tcds(tiny_refiner, tiny_tcd_folder, windows, monkeypatch):
    from posefix.hub import sha256_of
    from posefix.models.refiner import TCDGate, correction_size

    refiner = Refiner.from_pretrained(tiny_refiner)
    obs = windows[:, :50]
    own = TCD.from_pretrained(tiny_tcd_folder).forecast(obs, horizon=25, seed=3).positions
    forecast = own + 300.0
    whole = refiner.without("horizon-blend").refine(obs, forecast, seed=3).positions
    size = np.sort(correction_size(forecast, whole), axis=0)  # (B, 25): how far the Refiner moves each forecast
    middle = len(size) // 2
    edge = (size[middle - 1] + size[middle]) / 2  # half the windows on each side at every frame
    gate = TCDGate(tcd=str(tiny_tcd_folder), tcd_sha256=sha256_of(tiny_tcd_folder / "model.safetensors"),
                   edges=[edge.tolist()], shares=[[0.5] * 25, [1.0] * 25])
    # A zero horizon blend keeps the forecast as it is, so what moves it is the gate alone.
    gated = Refiner(refiner.config.model_copy(update={"horizon_blend": [0.0] * 25, "tcd_gate": gate}), refiner.network)
    assert gated.active_steps() == ["horizon-blend", "tcd-gate"]
    above = (correction_size(forecast, whole) > edge)[..., None, None]
    np.testing.assert_allclose(gated.refine(obs, forecast, seed=3).positions,
                               np.where(above, own, (own + forecast) / 2), atol=1e-2)
    np.testing.assert_allclose(gated.without("tcd-gate").refine(obs, forecast, seed=3).positions, forecast, atol=1e-3)
    other = Refiner(gated.config.model_copy(update={"tcd_gate": gate.model_copy(update={"tcd_sha256": "0" * 64})}),
                    refiner.network)
    with pytest.raises(PosefixInputError, match="fitted with TCD weights"):
        other.refine(obs, forecast, seed=3)
    with pytest.raises(ValueError, match="one more row of shares"):
        TCDGate.model_validate({**gate.model_dump(), "shares": [[1.0] * 25]})

    # Shares of a named predictor's own replace the bins for it, in a Pipeline too; other callers keep the bins.
    from posefix.adapters import ZeroVelocity
    from posefix.pipeline import Pipeline

    named = Refiner(gated.config.model_copy(update={"tcd_gate": gate.model_copy(update={"predictors": {"zero-velocity": [0.0] * 25}})}),
                    refiner.network)
    np.testing.assert_allclose(named.refine(obs, forecast, seed=3, predictor="zero-velocity").positions, forecast, atol=1e-3)
    np.testing.assert_allclose(named.refine(obs, forecast, seed=3, predictor="other").positions,
                               np.where(above, own, (own + forecast) / 2), atol=1e-2)
    held = np.repeat(obs[:, -1:], 25, axis=1)
    piped = Pipeline(predictor=ZeroVelocity(skeleton="cmu25"), post=named)(obs, horizon=25, seed=3)
    np.testing.assert_allclose(piped.refined, held, atol=1e-3)
    # Refining the same observation again (another predictor's forecast) reuses TCD's forecast of it, seeded alike.
    calls = []
    forecast_of = TCD.forecast
    monkeypatch.setattr(TCD, "forecast", lambda self, *a, **k: calls.append(k.get("seed")) or forecast_of(self, *a, **k))
    for seed, shifted in ((3, forecast), (3, forecast + 5.0), (4, forecast), (None, forecast), (None, forecast)):
        named.refine(obs, shifted, seed=seed, predictor="other")
    named.without("horizon-blend").refine(obs, forecast, seed=4)
    named.refine(obs[::-1].copy(), forecast, seed=4)
    assert calls == [4, None, None, 4]  # seed 3's was made above; a new seed, unseeded calls and a new observation draw anew
    with pytest.raises(ValueError, match="one share in"):
        TCDGate.model_validate({**gate.model_dump(), "predictors": {"zero-velocity": [0.5] * 24}})


def test_fitting_a_tcd_gate_writes_a_refiner_that_names_its_tcd(tiny_refiner, tiny_tcd_folder, data_root, windows, tmp_path):
    from posefix.hub import sha256_of
    from posefix.train.tcd_gate import FitTCDGateConfig, fit_tcd_gate

    refiner = Refiner.from_pretrained(tiny_refiner)
    with pytest.raises(PosefixInputError, match="held no train-split file out"):
        fit_tcd_gate(FitTCDGateConfig(model=str(tiny_refiner), tcd=str(tiny_tcd_folder), out=str(tmp_path / "no")), progress=False)
    held = Refiner(refiner.config.model_copy(update={"training": {**refiner.config.training, "held_out": ["soccer/soccer_1"]}}),
                   refiner.network).save_pretrained(tmp_path / "held")
    out = fit_tcd_gate(FitTCDGateConfig(model=str(held), tcd=str(tiny_tcd_folder), out=str(tmp_path / "gated"), data=str(data_root),
                                        forecasts=["zero-velocity", "constant-velocity"], stride=50, bins=2, shares=5),
                       progress=False)
    gated = Refiner.from_pretrained(out)
    gate = gated.config.tcd_gate
    assert gate.tcd_sha256 == sha256_of(tiny_tcd_folder / "model.safetensors") and len(gate.shares) == 2
    assert set(gate.fitted_on["error_ratio_to_better_by_frame"]) == {"zero-velocity", "constant-velocity"}
    assert set(gate.predictors) == {"zero-velocity", "constant-velocity"}  # their predictor keys
    assert all(max(r) <= 1.0 + 1e-4 for r in gate.fitted_on["error_ratio_to_better_by_frame_own_shares"].values())
    assert "train-split files held out" in gate.fitted_on["windows"]
    held_pose = np.repeat(windows[:, 49:50], 25, axis=1)
    assert gated.active_steps()[-1] == "tcd-gate"
    assert np.isfinite(gated.refine(windows[:, :50], held_pose, seed=0).positions).all()


def test_the_gate_sends_a_weak_predictor_to_tcd_and_averages_an_equal_one():
    from posefix.train.tcd_gate import choose_gate

    rng = np.random.default_rng(0)
    truth = rng.normal(0, 100, (400, 5, 4, 3))
    tcd = truth + rng.normal(0, 10, truth.shape)
    equal, weak = truth + rng.normal(0, 10, truth.shape), truth + rng.normal(0, 80, truth.shape)
    # The Refiner corrected the weak forecasts more: 20-40 mm against 0-10.
    sizes = {"equal": rng.uniform(0, 10, (400, 5)), "weak": rng.uniform(20, 40, (400, 5))}
    edges, shares, ratios = choose_gate({"equal": equal, "weak": weak}, sizes, tcd, truth, 2, np.linspace(0, 1, 11))
    assert edges.shape == (1, 5) and shares.shape == (2, 5) and (10 <= edges).all() and (edges <= 20).all()
    np.testing.assert_allclose(shares, [[0.5] * 5, [1.0] * 5])  # the mean of two equal forecasts; the weak one drops
    assert max(ratios["equal"]) < 0.8 and max(ratios["weak"]) == pytest.approx(1.0)  # below the better of the two

    # Sizes that do not tell them apart: one share for both, as close to TCD as leaves the equal one no worse than it was
    # (the weak one alone is 8 times TCD's error).
    blind = {"equal": rng.uniform(0, 10, (400, 5)), "weak": rng.uniform(0, 10, (400, 5))}
    _, shares, ratios = choose_gate({"equal": equal, "weak": weak}, blind, tcd, truth, 1, np.linspace(0, 1, 11))
    assert (shares >= 0.8).all() and max(ratios["equal"]) <= 1.001 and max(ratios["weak"]) < 1.25


def test_a_predictors_own_shares_are_its_best_share_of_the_way_to_tcd():
    from posefix.train.tcd_gate import choose_predictor_shares

    rng = np.random.default_rng(1)
    truth = rng.normal(0, 100, (400, 5, 4, 3))
    tcd = truth + rng.normal(0, 10, truth.shape)
    refined = {"equal": truth + rng.normal(0, 10, truth.shape), "weak": truth + rng.normal(0, 80, truth.shape),
               "strong": truth + rng.normal(0, 1, truth.shape)}
    shares, ratios = choose_predictor_shares(refined, tcd, truth, np.linspace(0, 1, 11))
    np.testing.assert_allclose(shares["equal"], [0.5] * 5)  # averaging two equal, independent errors
    assert min(shares["weak"]) >= 0.9 and max(shares["strong"]) <= 0.1
    assert max(ratios["equal"]) < 0.8 and all(max(r) <= 1.0 for r in ratios.values())


def test_a_predictor_key_names_the_weights_of_a_model():
    from posefix.adapters import ZeroVelocity
    from posefix.models.forecaster import ForecasterConfig, MLPForecaster
    from posefix.stages import predictor_key

    assert predictor_key(ZeroVelocity(skeleton="cmu25")) == "zero-velocity"
    mlp = MLPForecaster(ForecasterConfig(width=8, depth=1, weights_sha256="ab" * 32))
    assert predictor_key(mlp) == "mlp@" + "ab" * 6
    assert predictor_key(MLPForecaster(ForecasterConfig(width=8, depth=1))) == "mlp"

    class Anonymous:
        pass

    assert predictor_key(Anonymous()) == "Anonymous"


def test_the_forecast_benchmark_shows_what_the_blend_buys(tiny_refiner, data_root):
    from dataclasses import replace

    from posefix.bench.forecast import run_forecast_bench
    from posefix.bench.protocols import p1_windows

    full = p1_windows(data_root, task="forecast", quick=True)
    windows = replace(full, windows=full.windows[:4])
    refiner = Refiner.from_pretrained(tiny_refiner)
    blended = Refiner(refiner.config.model_copy(update={"horizon_blend": [0.0] * 25}), refiner.network)
    records = run_forecast_bench(windows, {"zero-velocity": ZeroVelocity()}, {}, refiner=blended, patterns=[], ablate=True)
    at_1s = {r.method: r.value for r in records if r.metric == "1000 ms" and r.kind == "deployable"}
    assert at_1s["zero-velocity + refiner"] == pytest.approx(at_1s["zero-velocity"], abs=1e-3)  # share 0 everywhere
    assert at_1s["zero-velocity + refiner without horizon-blend"] != pytest.approx(at_1s["zero-velocity"], abs=1e-3)
    plain = run_forecast_bench(windows, {"zero-velocity": ZeroVelocity()}, {}, refiner=refiner, patterns=[], ablate=True)
    assert not any("without" in r.method for r in plain)
    unablated = run_forecast_bench(windows, {"zero-velocity": ZeroVelocity()}, {}, refiner=blended, patterns=[])
    assert not any("without" in r.method for r in unablated)
    assert {r.method: r.value for r in unablated if r.metric == "1000 ms"}["zero-velocity + refiner"] == at_1s["zero-velocity + refiner"]


def test_the_blend_shares_are_those_whose_worst_predictor_gains_most():
    from posefix.train.horizon_blend import choose_blend

    rng = np.random.default_rng(0)
    truth = rng.normal(0, 100, (64, 3, 4, 3))
    # Frame 0: refining makes both predictors worse (keep the forecast); frame 2: it takes both to the truth
    # (keep all of it); frame 1: it helps one predictor and hurts the other as much (keep some).
    forecasts = {"a": truth + 30.0, "b": truth - 30.0}
    refined = {name: f.copy() for name, f in forecasts.items()}
    for name, f in forecasts.items():
        refined[name][:, 0] = f[:, 0] + (f[:, 0] - truth[:, 0])
        refined[name][:, 2] = truth[:, 2]
    refined["a"][:, 1] = truth[:, 1]
    refined["b"][:, 1] = forecasts["b"][:, 1] - 30.0
    shares, ratios = choose_blend(forecasts, refined, truth, np.linspace(0.0, 1.0, 11))
    assert shares[0] == 0.0 and shares[2] == 1.0 and 0.0 <= shares[1] < 0.5
    assert ratios["a"][0] == pytest.approx(1.0) and ratios["a"][2] == pytest.approx(0.0, abs=1e-6)
    assert max(ratios["a"][1], ratios["b"][1]) <= 1.0 + 1e-9


@pytest.mark.parametrize("change, message", [
    (lambda o, f: (o, f[:, :, :10]), "joints"),
    (lambda o, f: (o, np.where(np.arange(25)[None, :, None, None] == 3, np.nan, f)), "NaN"),
    (lambda o, f: (o[:2], f), "sequences"),
    (lambda o, f: (o[0], f), "both"),
])
def test_refiner_refuses_bad_input(tiny_refiner, windows, change, message):
    refiner = Refiner.from_pretrained(tiny_refiner)
    obs, forecast = change(windows[:, :50], np.repeat(windows[:, 49:50], 25, axis=1))
    with pytest.raises(PosefixInputError, match=message):
        refiner.refine(obs, forecast)
    with pytest.raises(PosefixInputError, match="strength"):
        refiner.refine(windows[:, :50], np.repeat(windows[:, 49:50], 25, axis=1), strength=0.0)


def test_fine_tuning_starts_from_a_refiner(tiny_refiner, tmp_path, data_root):
    config = TrainRefinerConfig(data=str(data_root), out=str(tmp_path), predictor="zero-velocity", init=str(tiny_refiner),
                                strengths=[], **TINY)
    tuned = Refiner.from_pretrained(train_refiner(config, progress=False))
    base = Refiner.from_pretrained(tiny_refiner)
    assert tuned.config.forecasts == ["zero-velocity"]
    assert tuned.config.normalisation == base.config.normalisation  # the scale the network learnt with is kept
    assert tuned.config.training["initialised_from"] == str(tiny_refiner)


def test_tcd_forecasts_from_incomplete_observations(tiny_tcd, windows):
    obs = windows[:, :50].copy()
    obs[:, 10:20, 3:8] = np.nan
    out = tiny_tcd.forecast(obs, horizon=25, samples=2, seed=0)
    assert out.positions.shape == (3, 25, 25, 3) and out.samples.shape == (2, 3, 25, 25, 3)
    assert np.isfinite(out.positions).all()
    # The short-term block repaired the observation and kept the observed joints.
    seen = ~np.isnan(obs).any(-1)
    np.testing.assert_allclose(out.repaired[seen], obs[seen], atol=1e-3)
    assert np.isfinite(out.repaired).all()
    # Horizons past one pass are forecast autoregressively; short observations are padded.
    assert tiny_tcd.forecast(obs[0, -20:], horizon=40, samples=1, seed=0).positions.shape == (40, 25, 3)
    # It is a Predictor.
    assert tiny_tcd.predict(torch.from_numpy(windows[:, :50]), 25).shape == (3, 25, 25, 3)
    assert tiny_tcd.config.training["short"]["iterations"] == 2
    assert tiny_tcd.config.short.future_decay == 0.8 and tiny_tcd.config.short_frames == 5


def test_tcd_refuses_bad_input(tiny_tcd, windows):
    with pytest.raises(PosefixInputError, match="joints"):
        tiny_tcd.forecast(windows[:, :50, :10])
    with pytest.raises(PosefixInputError, match="every joint missing"):
        tiny_tcd.forecast(np.full((50, 25, 3), np.nan, np.float32))
    with pytest.raises(PosefixInputError, match="horizon"):
        tiny_tcd.forecast(windows[:, :50], horizon=0)


def test_pipeline_hands_tcd_the_incomplete_observation(tiny_tcd, tiny_refiner, windows):
    obs = windows[0, :50].copy()
    obs[30:, 4:8] = np.nan
    out = Pipeline(predictor=tiny_tcd, post=Refiner.from_pretrained(tiny_refiner))(obs, horizon=25)
    assert out.forecast.shape == (25, 25, 3) and out.refined.shape == (25, 25, 3)
    assert np.isfinite(out.repaired).all()
    seen = ~np.isnan(obs).any(-1)
    np.testing.assert_allclose(out.repaired[seen], obs[seen], atol=1e-3)
    # Without a mask-reading predictor, missing joints still need a repair stage.
    with pytest.raises(PosefixInputError, match="no repair stage"):
        Pipeline(predictor=ZeroVelocity())(obs, horizon=25)
