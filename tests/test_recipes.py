"""Recipes: every shipped model's recipe runs end to end (a handful of steps on a few files), resumes, and
records where its weights came from."""

import json
import shutil

import pytest
from conftest import unpack_h36m
from typer.testing import CliRunner

from posefix import TCD, Refiner, Repairer
from posefix.cli import app
from posefix.errors import PosefixInputError
from posefix.hub import sha256_of
from posefix.models.forecaster import MLPForecaster
from posefix.train.recipe import available_recipes, load_recipe, run_recipe

FILES = ("walking/walking_1", "walking/walking_5", "jumping/jumping_1", "soccer/soccer_1")

# A handful of steps, small networks and few windows: what each recipe's stages read, shrunk.
QUICK = {
    "cmu25-repairer": ["*.iterations=3", 'repairer.held_out=["walking/walking_5"]', "repairer.speeds=[1.0]",
                       "repairer.depth=1", "repairer.width=32", "sampler.windows=4", "sampler.samplers=[[1,1],[2,2]]",
                       "gap-blend.stride=25", "gap-blend.draws=1", "end-correction.speeds=[1.0]", "end-correction.stride=25", "end-correction.phases=[0.0]",
                       "uncertainty.stride=25", 'uncertainty.patterns=["random-joints-0.4","gauss-25"]', "uncertainty.min_count=5"],
    "cmu25-stream-repairer": ["*.iterations=3", 'repairer.held_out=["walking/walking_5"]', "repairer.speeds=[1.0]",
                              "repairer.depth=1", "repairer.width=32", "sampler.windows=4", "sampler.samplers=[[1,1]]",
                              "gap-blend.stride=25", "gap-blend.draws=1", "end-correction.speeds=[1.0]",
                              "end-correction.stride=25", "end-correction.phases=[0.0]", "uncertainty.stride=25",
                              'uncertainty.patterns=["random-joints-0.4"]', "uncertainty.min_count=5"],
    "cmu25-mlp": ["forecaster.iterations=3", "forecaster.width=32", 'forecaster.held_out=["soccer/soccer_1"]', "forecaster.depth=1"],
    "cmu25-refiner": ["refiner.iterations=2", "refiner.strength_windows=4", "refiner.strengths=[0.5,1.0]",
                      'refiner.held_out=["soccer/soccer_1"]', "blend.stride=25", "gate.stride=25"],
    "cmu25-tcd": ["tcd.short_iterations=2", "tcd.long_iterations=2"],
    "h36m17-repairer": ["*.iterations=3", "repairer.depth=1", "repairer.width=32", "repairer.speeds=[1.0]",
                        "sampler.windows=4", "sampler.samplers=[[1,1],[1,2]]", "uncertainty.min_count=5",
                        'uncertainty.patterns=["random-joints-0.4","leg-arm"]', "gap-steps.pieces=2", "gap-steps.gaps=[60]",
                        "gap-steps.samples=1"],
    "h36m17-stream-repairer": ["*.iterations=3", "repairer.depth=1", "repairer.width=32", "repairer.speeds=[1.0]",
                               "sampler.windows=4", "sampler.samplers=[[1,1]]", "uncertainty.min_count=5",
                               'uncertainty.patterns=["random-joints-0.4"]', "gap-steps.pieces=2", "gap-steps.gaps=[60]",
                               "gap-steps.samples=1"],
    "h36m22-repairer": ["*.iterations=3", "repairer.depth=1", "repairer.width=32", "repairer.speeds=[1.0]",
                        "sampler.windows=4", "sampler.samplers=[[1,1]]", "uncertainty.min_count=5", "uncertainty.stride=25",
                        'uncertainty.patterns=["random-joints-0.4"]', "gap-steps.pieces=2", "gap-steps.gaps=[60]",
                        "gap-steps.samples=1"],
    "h36m22-mlp": ["forecaster.iterations=3", "forecaster.width=32", "forecaster.depth=1"],
    "h36m22-refiner": ["refiner.iterations=2", "refiner.strength_windows=4", "refiner.strengths=[0.5,1.0]",
                       "refiner.stride=25", "refiner.phases=[0.0]", "blend.stride=100", "gate.stride=100"],
    "h36m22-tcd": ["tcd.short_iterations=2", "tcd.long_iterations=2", "tcd.stride=25", "tcd.phases=[0.0]"],
}
LOADERS = {"repairer": Repairer, "refiner": Refiner, "tcd": TCD, "forecaster": MLPForecaster}


@pytest.fixture(scope="module")
def few_files(tmp_path_factory, data_root):
    """A CMU-Mocap folder whose train split holds four files (links to the real ones)."""
    root = tmp_path_factory.mktemp("few")
    for name in FILES:
        link = root / "train" / f"{name}.txt"
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to((data_root / "train" / f"{name}.txt").resolve())
    return root


@pytest.fixture(scope="module")
def few_h36m(tmp_path_factory):
    """A Human3.6M folder with one file of every train subject and of the validation subject S11."""
    subjects = ["S1", "S6", "S7", "S8", "S9", "S11"]
    unpacked = unpack_h36m(tmp_path_factory.mktemp("h36m-all"), *subjects)
    root = tmp_path_factory.mktemp("h36m-few")
    for subject in subjects:
        (root / subject).mkdir()
        (root / subject / "walking_1.txt").symlink_to(unpacked / subject / "walking_1.txt")
    return root


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory, request):
    """Each recipe's quick run, done once for the tests of this module: name -> its run folder."""
    runs = {}

    def quick_run(name):
        if name not in runs:
            recipe, _ = load_recipe(name)
            data = request.getfixturevalue("few_h36m" if recipe.skeleton.startswith("h36m") else "few_files")
            runs[name] = tmp_path_factory.mktemp(name) / "run"
            run_recipe(name, runs[name], overrides=QUICK[name], data=str(data), threads=1, progress=False,
                       log=lambda line: None)
        return runs[name]

    return quick_run


def final_copy(quick_runs, name, tmp_path):
    """A test's own copy of a recipe's final model folder (cards are written into it)."""
    return shutil.copytree(quick_runs(name) / "final", tmp_path / "final")


def test_every_shipped_model_has_a_recipe():
    from posefix.hub import available

    assert set(available_recipes()) == set(QUICK)
    assert {entry["name"] for entry in available()} <= set(QUICK)


@pytest.mark.parametrize("name", sorted(QUICK))
def test_recipe_runs_end_to_end_and_records_provenance(name, request, quick_runs):
    recipe, recipe_sha = load_recipe(name)
    data = request.getfixturevalue("few_h36m" if recipe.skeleton.startswith("h36m") else "few_files")
    run = quick_runs(name)
    final = run / "final"
    model = LOADERS[recipe.kind].from_pretrained(final)
    provenance = json.loads((final / "provenance.json").read_text())
    assert provenance["recipe"] == name and provenance["recipe_sha256"] == recipe_sha
    assert [s["name"] for s in provenance["stages"]] == [s.name for s in recipe.stages]
    assert provenance["weights_sha256"] == sha256_of(final / "model.safetensors") == model.config.weights_sha256
    assert provenance["overrides"] == [o.split("=")[0] + "=" + json.dumps(json.loads(o.split("=", 1)[1]))
                                       for o in QUICK[name]]
    # The data read, file by file, with checksums; parents by the sha256 of their weights.
    (files,) = provenance["data"].values()
    if recipe.skeleton.startswith("h36m"):  # the train subjects and the validation subject S11
        assert sorted(files) == sorted(f"{s}/walking_1.txt" for s in ("S1", "S6", "S7", "S8", "S9", "S11"))
        assert model.config.skeleton == recipe.skeleton
    else:
        assert sorted(files) == sorted(f"train/{f}.txt" for f in FILES)
    first = sorted(files)[0]
    assert files[first] == sha256_of(data / first)
    assert provenance["parents"] == {p: v.sha256 for p, v in recipe.parents.items()}
    for stage in provenance["stages"]:
        assert stage["config"]["out"].startswith(str(run / stage["name"]))
        assert stage["wall_time_s"] >= 0 and len(stage["weights_sha256"]) == 64
        assert stage["machine"] == provenance["machine"]  # each stage's own, kept by a resumed run
    assert provenance["code"]["posefix"] and provenance["machine"]["torch_threads"] == 1
    assert isinstance(provenance["machine"]["native_bfloat16"], bool) and provenance["machine"]["cpu_capability"]


def test_repairer_recipe_chains_its_stages(quick_runs):
    model = Repairer.from_pretrained(quick_runs("cmu25-repairer") / "final")
    training = model.config.training
    assert training["held_out"] == ["walking/walking_5"]
    assert "held out of training" in training["sampler_choice"]["how"]  # chosen on the held-out file
    assert model.end_correction is not None and training["end_correction"]["held_out"] == ["walking/walking_5"]
    assert model.config.gap_blend is not None and training["gap_blend"]["held_out"] == ["walking/walking_5"]
    assert "1 train-split files held out" in training["gap_blend"]["fitted_on"]
    calibration = model.config.uncertainty
    assert set(calibration.held_out_coverage) == {"random-joints-0.4", "gauss-25"}
    assert "held out of training" in calibration.fitted_on
    assert calibration.span_exponent > 0  # longer gaps are repaired worse, within a span bin too
    # Both sides' limbs are hidden in training, so no window is repaired as its mirror image.
    assert set(model.config.occluded_limbs) == {"left_arm", "right_leg", "right_arm", "left_leg"}


def test_resume_keeps_finished_stages_and_refuses_other_settings(few_files, tmp_path):
    lines = []
    out = tmp_path / "run"
    first = run_recipe("cmu25-mlp", out, overrides=QUICK["cmu25-mlp"], data=str(few_files), progress=False, log=lines.append)
    weights = sha256_of(first / "model.safetensors")
    with pytest.raises(PosefixInputError, match="--resume"):
        run_recipe("cmu25-mlp", out, overrides=QUICK["cmu25-mlp"], data=str(few_files), progress=False, log=lines.append)
    lines.clear()
    again = run_recipe("cmu25-mlp", out, resume=True, overrides=QUICK["cmu25-mlp"], data=str(few_files), progress=False,
                       log=lines.append)
    assert sha256_of(again / "model.safetensors") == weights
    assert any("done earlier" in line for line in lines)
    changed = QUICK["cmu25-mlp"][:-1] + ["forecaster.depth=2"]
    with pytest.raises(PosefixInputError, match="other settings.*depth"):
        run_recipe("cmu25-mlp", out, resume=True, overrides=changed, data=str(few_files), progress=False, log=lines.append)


def test_a_parent_with_other_weights_is_refused(tmp_path):
    recipe = json.loads(load_recipe("cmu25-tcd")[0].model_dump_json())
    recipe["parents"]["cmu25-repairer"]["sha256"] = "0" * 64
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    with pytest.raises(PosefixInputError, match="parent 'cmu25-repairer'.*sha256"):
        run_recipe(path, tmp_path / "run", progress=False, log=lambda line: None)
    del recipe["parents"]["cmu25-repairer"]
    path.write_text(json.dumps(recipe))
    with pytest.raises(PosefixInputError, match="neither an earlier stage"):
        run_recipe(path, tmp_path / "run", progress=False, log=lambda line: None)


@pytest.mark.parametrize("args, message", [
    (["--recipe", "cmu25-mlp"], "needs --out"),
    (["--recipe", "nope", "--out", "x"], "no recipe 'nope'"),
    (["--recipe", "cmu25-mlp", "--out", "x", "--set", "iterations=3"], "STAGE.FIELD=VALUE"),
    (["--recipe", "cmu25-mlp", "--out", "x", "--set", "refiner.iterations=3"], "no stage 'refiner'"),
    (["--recipe", "cmu25-mlp", "--out", "x", "--set", "forecaster.iterations=-1"], "iterations"),
    (["--recipe", "cmu25-mlp", "--out", "x", "--set", "forecaster.nonsense=1"], "nonsense"),
])
def test_cli_recipe_errors(args, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(app, ["train"] + args)
    assert result.exit_code != 0
    assert message in str(result.exception) + result.output
    assert not (tmp_path / "x").exists()


def test_cli_lists_recipes():
    result = CliRunner().invoke(app, ["train", "--list"])
    assert result.exit_code == 0
    for name in QUICK:
        assert name in result.output


def test_card_is_written_from_provenance_and_records(quick_runs, tmp_path):
    final = final_copy(quick_runs, "cmu25-repairer", tmp_path)

    def record(method, metric, value, corruption="random-joints-0.4"):
        return {"method": method, "corruption": corruption, "metric": metric, "value": value, "n_windows": 189,
                "seconds": 1.0, "task": "repair", "protocol": "cmu25@25fps", "kind": "deployable"}

    records = [record("linear-interp", "r-ADE", 13.3), record("pca", "r-ADE", 10.3), record("repairer", "r-ADE", 4.4),
               record("repairer without rigid-projection", "r-ADE", 4.9), record("repairer", "within uncertainty", 0.91),
               record("repairer", "uncertainty rank correlation", 0.72), record("input (no repair)", "MPJPE", 46.7, "estimator"),
               record("savitzky-golay (7, 2) (denoise)", "MPJPE", 45.0, "estimator"),
               record("repairer (denoise)", "acceleration error", 3.2, "estimator")]
    (tmp_path / "repair.json").write_text(json.dumps(records))
    forecasts = [dict(record(method, "80 ms", value, "leg-arm"), task="pipeline")
                 for method, value in (("repairer + mlp", 13.6), ("repairer without span-scaling + mlp", 17.2),
                                       ("linear-interp + mlp", 19.0))]
    (tmp_path / "pipeline.json").write_text(json.dumps(forecasts))
    result = CliRunner().invoke(app, ["card", str(final), "--repair", str(tmp_path / "repair.json"),
                                      "--pipeline-ablation", str(tmp_path / "pipeline.json")])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    assert "| repairer without span-scaling + mlp | 17.2 |" in card and "linear-interp + mlp" not in card
    assert card.startswith("# cmu25-repairer\n\n> r-ADE 4.4 mm at random-joints-0.4 (linear interpolation 13.3, PCA 10.3)")
    assert "posefix train --recipe cmu25-repairer" in card and "*.iterations=3" in card  # the overrides are named
    assert "| repairer without rigid-projection | 4.9 |" in card
    assert "| test windows: fraction within | 0.91 |" in card and "held-out train files (fitted there)" in card
    assert "(1 + joint speed / 100 mm/s)^" in card and "(1 + gap span in frames)^" in card  # the recipe's terms
    assert "| savitzky-golay (7, 2) (denoise) | 45.0 |" in card and "| repairer (denoise) | 3.2 |" in card
    assert "`posefix bench --protocol cmu25@25fps --task repair`, P1 test windows" in card
    assert "## Data licence" in card and "CMU Graphics Lab" in card
    provenance = json.loads((final / "provenance.json").read_text())
    assert "## Sampler choice" in card and provenance["weights_sha256"] in card
    bfloat16 = "bfloat16 arithmetic" if provenance["machine"]["native_bfloat16"] else "no bfloat16 arithmetic"
    assert f"{provenance['machine']['cpu_capability']}, {bfloat16})," in card  # the CPU the wall times belong to
    native = provenance["machine"]["native_bfloat16"]  # the recipe asks for bfloat16: the card says what ran
    assert ("width 32, bfloat16 forward pass" if native else "width 32, float32 forward pass (bfloat16 asked for") in card
    bare = tmp_path / "bare"
    bare.mkdir()
    result = CliRunner().invoke(app, ["card", str(bare), "--repair", str(tmp_path / "repair.json")])
    assert result.exit_code != 0 and "no provenance.json" in str(result.exception) + result.output


def test_a_stream_repairers_card_carries_the_live_benchmark(quick_runs, tmp_path):
    final = final_copy(quick_runs, "cmu25-stream-repairer", tmp_path)

    def record(method, metric, value, corruption="random-joints-0.4", task="repair"):
        return {"method": method, "corruption": corruption, "metric": metric, "value": value, "n_windows": 40,
                "seconds": 1.0, "task": task, "protocol": "cmu25@25fps", "kind": "deployable"}

    (tmp_path / "repair.json").write_text(json.dumps([record("linear-interp", "r-ADE", 13.3), record("pca", "r-ADE", 10.3),
                                                      record("repairer", "r-ADE", 4.7)]))
    live = [record(method, metric, value, corruption, "stream")
            for method, base in (("stream (1 sample)", 7.0), ("cmu25 (offline model): stream (1 sample)", 12.0))
            for corruption, extra in (("leg-arm", 0.5), ("estimator", 1.5))
            for metric, value in (("ms per frame (median)", base + extra), ("newest-frame r-ADE (mm)", 6.0 + extra))]
    (tmp_path / "stream.json").write_text(json.dumps(live))
    result = CliRunner().invoke(app, ["card", str(final), "--repair", str(tmp_path / "repair.json"),
                                      "--stream", str(tmp_path / "stream.json")])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    # The headline gives the stream's own latency on its slowest pattern, not the offline model's beside it.
    assert card.startswith("# cmu25-stream-repairer\n\n> r-ADE 4.7 mm at random-joints-0.4 (linear interpolation 13.3, "
                           "PCA 10.3); live, 8.5 ms per pushed frame (median, slowest pattern) on 2 CPU threads\n")
    live_section = card.split("## Live repair (`posefix bench --protocol cmu25@25fps --task stream`, 40 windows)")[1]
    assert "| leg-arm | 7.50 | 6.50 |" in live_section and "| estimator | 13.50 | 7.50 |" in live_section
    assert live_section.index("`stream (1 sample)`") < live_section.index("`cmu25 (offline model): stream (1 sample)`")


def forecast_record(method, value, corruption="clean", kind="deployable", ms=1000):
    """One record of `posefix bench --protocol h36m22@25fps --task forecast --json`."""
    return {"method": method, "corruption": corruption, "metric": f"{ms} ms", "value": value, "n_windows": 2816,
            "seconds": 1.0, "task": "forecast", "protocol": "h36m22@25fps", "kind": kind}


def test_forecaster_card_is_written_from_provenance_and_forecast_records(quick_runs, tmp_path):
    final = final_copy(quick_runs, "h36m22-mlp", tmp_path)

    r = forecast_record
    records = [r("mlp", 11.0, ms=80), r("zero-velocity", 153.2), r("constant-velocity", 190.0), r("mlp", 112.5),
               r("mlp without mirror-average", 113.1), r("PGBIG (published)", 107.4, kind="published"), r("tcd", 104.0),
               r("published: TCD oracle best-of-5", 100.1, kind="published oracle best-of-5"),
               r("repairer + mlp", 113.0, "leg-arm"), r("repairer + zero-velocity", 153.9, "leg-arm"),
               {**r("mlp", 2.0), "metric": "predictor ms/window", "kind": "timing"}]
    (tmp_path / "forecast.json").write_text(json.dumps(records))
    missing = CliRunner().invoke(app, ["card", str(final), "--repair", str(tmp_path / "forecast.json")])
    assert missing.exit_code != 0 and "pass --forecast" in str(missing.exception) + missing.output
    result = CliRunner().invoke(app, ["card", str(final), "--forecast", str(tmp_path / "forecast.json"),
                                      "--limit", "Trained on clean windows only."])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    assert card.startswith("# h36m22-mlp\n\n> MPJPE 112.5 mm at 1000 ms on clean input (zero-velocity 153.2, "
                           "constant-velocity 190.0; PGBIG (published) 107.4)")
    assert "| mlp | 11.0 | 112.5 |" in card and "| zero-velocity | - | 153.2 |" in card
    assert "| mlp without mirror-average | - | 113.1 |" in card  # what its own inference step buys
    assert "| PGBIG (published) | - | 107.4 |" in card
    assert "| published: TCD oracle best-of-5 | 100.1 |" in card.split("Oracle best-of-N rows")[1]
    assert "| repairer + mlp | 113.0 |" in card
    assert "| tcd |" not in card and "repairer + zero-velocity" not in card and "ms/window" not in card
    assert "posefix train --recipe h36m22-mlp" in card and "- Trained on clean windows only." in card
    assert "## Data licence" in card and "Human3.6M" in card
    # What the network reads is said from the config (the recipe's model reads the poses).
    assert "the last 50 frames, the poses themselves, go to the DCT domain" in card
    config = json.loads((final / "config.json").read_text())
    (final / "config.json").write_text(json.dumps({**config, "pose_input": False}))
    CliRunner().invoke(app, ["card", str(final), "--forecast", str(tmp_path / "forecast.json")])
    assert "the last 50 frames, relative to the last one, go to the DCT domain" in (final / "CARD.md").read_text()


def test_refiner_card_sets_each_predictor_beside_its_refined_rows(quick_runs, tmp_path):
    final = final_copy(quick_runs, "h36m22-refiner", tmp_path)

    r = forecast_record
    records = [r("zero-velocity", 150.0), r("zero-velocity + refiner", 120.0), r("mlp", 100.0), r("mlp + refiner", 98.0),
               r("mlp + refiner oracle best-of-5", 80.0, kind="oracle best-of-5"),
               r("mlp + refiner without horizon-blend", 97.0), r("repairer + mlp", 101.0, "leg-arm"),
               r("repairer + mlp + refiner", 99.0, "leg-arm"), r("tcd", 110.0),
               {"method": "refiner", "corruption": "clean", "metric": "ms/forecast @ batch 1", "value": 40.0, "n_windows": 1,
                "seconds": 1.0, "task": "speed", "protocol": "h36m22@25fps", "kind": "timing"}]
    (tmp_path / "forecast.json").write_text(json.dumps(records))
    result = CliRunner().invoke(app, ["card", str(final), "--forecast", str(tmp_path / "forecast.json")])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    assert card.startswith("# h36m22-refiner\n\n> MPJPE at 1000 ms on clean input, refined: zero-velocity 150.0 -> 120.0, "
                           "mlp 100.0 -> 98.0 mm")
    assert "| mlp + refiner oracle best-of-5 | 80.0 |" in card.split("Oracle best-of-N rows")[1]
    assert "| repairer + mlp + refiner | 99.0 |" in card and "| refiner | 40.0 |" in card
    assert "| tcd | 110.0 |" in card  # the gate's TCD beside the refined rows
    assert "| mlp + refiner without horizon-blend | 97.0 |" in card
    blend = json.loads((final / "config.json").read_text())["horizon_blend"]
    assert len(blend) == 25 and f"| share of the correction kept | {blend[1]:.2f} |" in card  # 80 ms: the 2nd frame
    assert "| mlp: error ratio (validation) |" in card and "windows of the Human3.6M validation split" in card
    assert "A generic Refiner for the `h36m22` skeleton" in card and "Human3.6M" in card
    # The recipe's last stage fits a TCD gate: the card shows its shares at the benchmark's horizons (80 ms: 2nd frame).
    gate = json.loads((final / "config.json").read_text())["tcd_gate"]
    assert "## TCD gate" in card and f"| share, correction-size bin 1 of 3 | {gate['shares'][0][1]:.2f} |" in card
    assert sorted(key.split("@")[0] for key in gate["predictors"]) == ["constant-velocity", "mlp", "zero-velocity"]
    assert f"| share for `zero-velocity` when named | {gate['predictors']['zero-velocity'][1]:.2f} |" in card

    # A Refiner with another TCD gate: the card shows each bin's share at the benchmark's horizons.
    config = json.loads((final / "config.json").read_text())
    config["tcd_gate"] = {"tcd": "h36m22-tcd", "tcd_sha256": "0" * 64, "edges": [[30.0] * 25], "shares": [[0.4] * 25, [0.9] * 25],
                          "predictors": {"mlp@0123456789ab": [0.25] * 25},
                          "fitted_on": {"forecasts": ["mlp"], "windows": "10 windows", "error_ratio_to_better_by_frame": {"mlp": [0.97] * 25},
                                        "error_ratio_to_better_by_frame_own_shares": {"mlp": [0.95] * 25}}}
    (final / "config.json").write_text(json.dumps(config))
    records.append(r("mlp + refiner without tcd-gate", 99.5))
    (tmp_path / "forecast.json").write_text(json.dumps(records))
    result = CliRunner().invoke(app, ["card", str(final), "--forecast", str(tmp_path / "forecast.json")])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    assert "## TCD gate" in card and "| share, correction-size bin 2 of 2 | 0.90 |" in card and "| bin edge 1 (mm) | 30.00 |" in card
    assert "| mlp: error / the better of refined and TCD (validation) | 0.97 |" in card
    assert "| share for `mlp@0123456789ab` when named | 0.25 |" in card
    assert "| mlp with its own shares: error / the better (validation) | 0.95 |" in card
    assert "| mlp + refiner without tcd-gate | 99.5 |" in card


def test_the_gap_steps_stage_drops_a_long_gap_step_only_where_it_does_not_pay(quick_runs):
    model = Repairer.from_pretrained(quick_runs("h36m17-repairer") / "final")
    chosen = model.config.training["gap_steps"]
    assert set(chosen["r_ade_mm"]) == {"repairer", "without sparse-window-fallback", "without unseen-joint-interpolation"}
    assert set(chosen["r_ade_mm"]["repairer"]) == {"all-missing-60", "leg-missing-60"} and "validation split" in chosen["on"]
    mean = chosen["mean_r_ade_mm"]
    assert chosen["dropped"] == [s for s in ("sparse-window-fallback", "unseen-joint-interpolation")
                                 if mean[f"without {s}"] <= mean["repairer"]]
    assert not set(chosen["dropped"]) & set(model.config.inference)
    assert {"sparse-window-fallback", "unseen-joint-interpolation"} - set(chosen["dropped"]) <= set(model.config.inference)


def test_the_h36m_recipes_calibrate_by_the_share_of_the_frame_missing_and_the_card_says_so(quick_runs, tmp_path):
    final = final_copy(quick_runs, "h36m17-repairer", tmp_path)
    calibration = Repairer.from_pretrained(final).config.uncertainty
    assert calibration.frame_share_weight == 1.0 and set(calibration.held_out_coverage) == {"random-joints-0.4", "leg-arm"}
    records = [{"method": method, "corruption": "random-joints-0.4", "metric": "r-ADE", "value": value, "n_windows": 10,
                "seconds": 1.0, "task": "repair", "protocol": "h36m17@25fps", "kind": "deployable"}
               for method, value in (("repairer", 3.0), ("linear-interp", 9.0), ("pca", 8.0))]
    (tmp_path / "repair.json").write_text(json.dumps(records))
    result = CliRunner().invoke(app, ["card", str(final), "--repair", str(tmp_path / "repair.json")])
    assert result.exit_code == 0, result.output
    assert "the gap span taken x (1 + 1 x the share of its frame's joints missing)" in (final / "CARD.md").read_text()


def test_a_resumed_runs_card_says_which_code_each_stage_ran(quick_runs, tmp_path):
    from posefix.cards import training_section

    final = final_copy(quick_runs, "h36m17-repairer", tmp_path)
    provenance = json.loads((final / "provenance.json").read_text())
    provenance["stages"][-1]["code"] = {"posefix": "0.1.0", "git_commit": "f" * 40, "git_dirty": False}
    provenance["stages"][-1]["config"]["threads"] = 1
    (final / "provenance.json").write_text(json.dumps(provenance))
    earlier = provenance["stages"][0]["code"]["git_commit"][:10]
    text = training_section(final, json.loads((final / "config.json").read_text()))
    assert f"resumed: stages 1-4 at {earlier}" in text and "stage 5 at ffffffffff (1 thread)" in text
    assert "  1. `repairer` (train-repairer" in text and "  5. `gap-steps` (choose-gap-steps" in text
    assert "machine not recorded" not in text and " on " not in text.split("resumed:")[1].split("\n")[0]
    assert "the run that finished it" not in text


def test_a_resumed_runs_card_names_the_machine_of_each_stage_and_the_precision_its_training_ran_in(quick_runs, tmp_path):
    from posefix.cards import training_section

    final = final_copy(quick_runs, "h36m17-repairer", tmp_path)
    provenance = json.loads((final / "provenance.json").read_text())
    for stage in provenance["stages"][:2]:  # kept from a run older than the per-stage machine record
        del stage["machine"]
    later = {**provenance["machine"], "processor": "Later CPU", "cpu_capability": "AVX2", "native_bfloat16": False}
    for stage in provenance["stages"][2:]:
        stage["machine"], stage["code"] = later, {"posefix": "0.1.0", "git_commit": "f" * 40, "git_dirty": False}
    provenance["machine"] = later
    (final / "provenance.json").write_text(json.dumps(provenance))
    config = json.loads((final / "config.json").read_text())
    earlier = provenance["stages"][0]["code"]["git_commit"][:10]
    text = training_section(final, config | {"training": {**config["training"], "precision": "bfloat16"}})
    assert f"stages 1-2 at {earlier} (1 thread; its machine not recorded)" in text
    assert "stages 3-5 at ffffffffff (1 thread; on Later CPU, AVX2, no bfloat16 arithmetic)" in text
    assert "min in all, the run that finished it on " in text  # its machine is not every stage's
    # The training recorded bfloat16, though the machine that resumed the run has none.
    assert "width 32, bfloat16 forward pass" in text
    text = training_section(final, config | {"training": {**config["training"], "precision": "float32"}})
    assert "width 32, float32 forward pass (bfloat16 asked for" in text


@pytest.mark.parametrize("moved", [False, True])
def test_a_card_says_how_the_checkout_changed_during_the_run(quick_runs, tmp_path, moved):
    from posefix.cards import training_section

    final = final_copy(quick_runs, "h36m17-repairer", tmp_path)
    provenance = json.loads((final / "provenance.json").read_text())
    started = {**provenance["code"], "git_dirty": False}
    provenance["code"] = started
    provenance["checkout_at_end"] = {**started, "git_dirty": True, **({"git_commit": "e" * 40} if moved else {})}
    (final / "provenance.json").write_text(json.dumps(provenance))
    text = training_section(final, json.loads((final / "config.json").read_text()))
    assert ("the checkout moved to eeeeeeeeee during the run" in text) == moved
    assert ("the checkout had uncommitted changes by the end of the run" in text) != moved
    assert "(uncommitted changes)" not in text


def test_tcd_card_keeps_its_own_rows_and_not_the_refiners_ablations(quick_runs, tmp_path):
    final = final_copy(quick_runs, "h36m22-tcd", tmp_path)

    r = forecast_record
    records = [r("zero-velocity", 150.0), r("tcd", 120.0), r("tcd oracle best-of-5", 125.0, kind="oracle best-of-5"),
               r("mlp", 100.0), r("zero-velocity + refiner without tcd-gate", 140.0),
               r("zero-velocity + refiner without tcd-gate oracle best-of-5", 139.0, kind="oracle best-of-5"),
               r("repairer + tcd", 121.0, "leg-arm"), r("repairer + mlp + refiner without tcd-gate", 99.0, "leg-arm")]
    (tmp_path / "forecast.json").write_text(json.dumps(records))
    result = CliRunner().invoke(app, ["card", str(final), "--forecast", str(tmp_path / "forecast.json")])
    assert result.exit_code == 0, result.output
    card = (final / "CARD.md").read_text()
    assert card.startswith("# h36m22-tcd\n\n> MPJPE 120.0 mm at 1000 ms on clean input (zero-velocity 150.0)")
    assert "| tcd oracle best-of-5 | 125.0 |" in card.split("Oracle best-of-N rows")[1]
    assert "| repairer + tcd | 121.0 |" in card and "| mlp | 100.0 |" in card
    assert "tcd-gate" not in card


def test_card_tables_put_horizons_in_time_order():
    from posefix.cards import markdown_table

    records = [{"method": "a", "metric": "80 ms", "value": 1.0}, {"method": "a", "metric": "320 ms", "value": 2.0},
               {"method": "b", "metric": "160 ms", "value": 3.0}]
    assert markdown_table(records, "method", "metric").splitlines()[0] == "| method | 80 ms | 160 ms | 320 ms |"
    assert "| b | - | 3.0 | - |" in markdown_table(records, "method", "metric")
