import subprocess
import sys

import numpy as np
import pytest

from posefix.corrupt import corrupt
from posefix.io import load, save

POSEFIX = [sys.executable, "-m", "posefix.cli"]


def run(*args, cwd=None):
    return subprocess.run([*POSEFIX, *map(str, args)], capture_output=True, text=True, cwd=cwd)


@pytest.fixture
def clean_file(tmp_path, walking):
    return save(tmp_path / "walk.npz", walking)


def test_help_reads_like_a_manual():
    out = run("--help")
    assert out.returncode == 0
    for command in ("convert", "corrupt", "repair", "predict", "plot", "bench", "train", "models", "demo"):
        assert command in out.stdout
    repair_help = run("repair", "--help").stdout
    assert "--steps" in repair_help and "--denoise" in repair_help and "uncertainty" in repair_help
    train_help = run("train", "--help").stdout
    for command in ("repairer", "end-correction", "refiner", "tcd", "forecaster"):
        assert command in train_help
    predict_help = run("predict", "--help").stdout
    assert "--refine" in predict_help and "tcd" in predict_help


def test_help_answers_without_loading_torch():
    # The package imports its models on first use, so help and argument errors answer at once; every name still resolves.
    probe = "import sys, posefix, posefix.cli; assert 'torch' not in sys.modules; " \
            "print(all(getattr(posefix, name) is not None for name in posefix.__all__))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "True", out.stderr


def test_convert_corrupt_repair_predict_plot(tmp_path, data_root, clean_file):
    converted = tmp_path / "conv.npz"
    assert run("convert", data_root / "test/walking/walking_1.txt", "-o", converted).returncode == 0
    assert load(converted).positions.shape == (75, 25, 3)
    before = clean_file.read_bytes()
    occluded = tmp_path / "occ.npz"
    out = run("corrupt", clean_file, "--pattern", "random-joints-0.3", "-o", occluded)
    assert out.returncode == 0, out.stderr
    assert clean_file.read_bytes() == before
    assert 0.2 < 1 - load(occluded).mask.mean() < 0.4
    out = run("repair", occluded, "--method", "linear")
    assert out.returncode == 0, out.stderr
    repaired = load(tmp_path / "occ.repaired.npz")
    assert np.isfinite(repaired.positions).all() and (~repaired.extras["observed_mask"]).sum() == (~load(occluded).mask).sum()
    out = run("predict", tmp_path / "occ.repaired.npz", "--predictor", "constant-velocity", "--horizon", "10")
    assert out.returncode == 0, out.stderr
    forecast = load(tmp_path / "occ.repaired.forecast.npz")
    assert forecast.extras["forecast"].shape == (10, 25, 3)
    for suffix in (".png", ".gif"):
        picture = tmp_path / f"pic{suffix}"
        out = run("plot", tmp_path / "occ.repaired.forecast.npz", "-o", picture)
        assert out.returncode == 0, out.stderr
        assert picture.stat().st_size > 1000


@pytest.mark.parametrize(
    "args,message",
    [
        (("repair", "{missing}"), "no such file"),
        (("repair", "{text}"), "not an .npz"),
        (("corrupt", "{clean}", "--pattern", "blur"), "unknown corruption"),
        (("corrupt", "{clean}", "--pattern", "leg-arm", "-o", "{clean}"), "output path is the input"),
        (("predict", "{clean}", "--predictor", "lstm"), "unknown predictor"),
        (("predict", "{occluded}"), "no repair stage"),
        (("convert", "{text}"), "not an .npz archive"),
        (("convert", "{rows}"), "values a line"),
        (("plot", "{clean}", "-o", "{tmp}/x.jpg"), ".png"),
        (("train", "repairer", "--end-weight", "-1", "--out", "{tmp}/run"), "--end-weight: Input should be greater"),
        (("train", "refiner", "--iterations", "0", "--out", "{tmp}/run"), "--iterations: Input should be greater"),
        (("train", "end-correction", "--frames", "0", "--out", "{tmp}/run"), "--frames: Input should be greater"),
        (("train", "end-correction", "--pattern", "gauss-25", "--out", "{tmp}/run"), "--pattern: Value error, 'gauss-25': not a pattern with exact"),
        (("train", "repairer", "--pattern", "leg", "--out", "{tmp}/run"), "--pattern: Value error, unknown training corruption"),
    ],
)
def test_bad_input_exits_2_with_one_line_reason(tmp_path, clean_file, walking, args, message):
    text = tmp_path / "notes.npz"
    text.write_text("1,2,3\n")
    broken = corrupt(walking.positions, "leg-arm", np.random.default_rng(0), walking.skeleton)
    occluded = save(tmp_path / "occluded.npz", walking.with_positions(broken.positions, broken.mask))
    rows = tmp_path / "rows.txt"
    rows.write_text("1,2,3\n")
    names = {"missing": tmp_path / "nope.npz", "text": text, "rows": rows, "clean": clean_file, "occluded": occluded, "tmp": tmp_path}
    before = clean_file.read_bytes()
    out = run(*[a.format(**names) for a in args])
    assert out.returncode == 2, out.stdout + out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) <= 3
    assert clean_file.read_bytes() == before


def test_bench_quick_repair_and_forecast(tmp_path):
    json_path = tmp_path / "bench.json"
    # Two patterns keep it quick; test_bench runs the baselines over every pattern.
    out = run("bench", "--task", "repair", "--quick", "--model", "none", "--corruption", "leg-arm", "--corruption", "missing-frames",
              "--json", json_path)
    assert out.returncode == 0, out.stderr
    assert "linear-interp" in out.stdout and "missing-frames" in out.stdout
    assert "linear-interp @ 60 fps" in out.stdout and "pca @ 120 fps" in out.stdout  # the same windows at other rates
    import json

    records = json.loads(json_path.read_text())
    assert {r["method"] for r in records} >= {"linear-interp", "pca"}
    assert all({"method", "corruption", "metric", "value", "n_windows", "seconds"} <= set(r) for r in records)
    out = run("bench", "--task", "forecast", "--quick", "--model", "none", "--tcd", "none", "--corruption", "none",
              "--json", json_path)
    assert out.returncode == 0, out.stderr
    assert "zero-velocity" in out.stdout and "1000 ms" in out.stdout
    assert "zero-velocity + refiner" in out.stdout and "speed at batch 1" in out.stdout
    assert "without tcd-gate" not in out.stdout  # the Refiner's ablation rows come with --ablate
    scored = {r["corruption"] for r in json.loads(json_path.read_text()) if r["kind"] == "deployable"}
    assert scored == {"clean"}  # 'none': the clean input alone


def test_bench_runs_only_the_chosen_corruptions_and_names_unknown_ones(tmp_path):
    json_path = tmp_path / "bench.json"
    out = run("bench", "--task", "repair", "--quick", "--model", "none", "--corruption", "leg-arm", "--json", json_path)
    assert out.returncode == 0, out.stderr
    import json

    assert {r["corruption"] for r in json.loads(json_path.read_text())} == {"leg-arm"}
    out = run("bench", "--task", "repair", "--quick", "--model", "none", "--corruption", "leg-only")
    assert out.returncode != 0
    assert "unknown corruption leg-only" in out.stderr and "random-joints-0.4" in out.stderr


def test_bench_long_times_one_repair_per_length_beside_linear_interpolation(tmp_path):
    json_path = tmp_path / "long.json"
    out = run("bench", "--task", "long", "--length", "120", "--length", "600", "--json", json_path)
    assert out.returncode == 0, out.stderr
    import json

    records = json.loads(json_path.read_text())
    assert {(r["method"], r["corruption"]) for r in records} == {
        (m, f"{n} frames") for m in ("linear-interp", "repairer") for n in (120, 600)}
    assert all(r["value"] >= 0 for r in records) and "peak MB above start" in out.stdout


def test_bench_gaps_shows_what_the_steps_for_gaps_longer_than_a_window_buy(tmp_path):
    json_path = tmp_path / "gaps.json"
    out = run("bench", "--task", "gaps", "--quick", "--gap", "60", "--ablate", "--json", json_path)
    assert out.returncode == 0, out.stderr
    import json

    score = {(r["method"], r["corruption"]): r["value"] for r in json.loads(json_path.read_text())}
    assert set(score) == {(m, p) for p in ("all-missing-60", "leg-missing-60") for m in (
        "linear-interp", "repairer", "repairer without sparse-window-fallback", "repairer without unseen-joint-interpolation")}
    # A leg that a whole window never sees: the network alone is far off, interpolation across the gap less so.
    assert score[("repairer without unseen-joint-interpolation", "leg-missing-60")] > 1.1 * score[("repairer", "leg-missing-60")]
    assert score[("repairer", "leg-missing-60")] < 0.9 * score[("linear-interp", "leg-missing-60")]
    # Windows that see almost nothing: the network extrapolates from one side, interpolation does better.
    assert score[("repairer without sparse-window-fallback", "all-missing-60")] > score[("repairer", "all-missing-60")]
    out = run("bench", "--task", "gaps", "--protocol", "cmu-literature")
    assert out.returncode != 0 and "whole recordings" in out.stderr
    out = run("bench", "--task", "gaps", "--quick", "--model", "none", "--gap", "250")
    assert out.returncode != 0 and "middle third" in out.stderr
