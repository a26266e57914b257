"""Write the CARD.md of the TCD and Refiner folders from `posefix bench --task forecast` JSON.

    posefix bench --task forecast --json runs/forecast.json
    posefix bench --task pipeline --predictor mlp --refiner runs/refiner-mlp/final --corruption leg-arm --json runs/tuned.json
    python scripts/write_forecast_cards.py --forecast runs/forecast.json --tuned runs/tuned.json \
        --tcd-command "..." --refiner-command "..." --tuned-command "..."

Every number in the cards comes from those records; nothing is typed in by hand.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from posefix.cards import markdown_table

ROOT = Path(__file__).resolve().parents[1] / "pretrained"


def _value(records, method, condition, metric="1000 ms"):
    for r in records:
        if r["method"] == method and r["corruption"] == condition and r["metric"] == metric and r["kind"] != "timing":
            return r["value"]
    raise KeyError((method, condition, metric))


def _scores(records, condition=None, methods=None):
    return [r for r in records if r["kind"] != "timing" and r["metric"].endswith(" ms") and r["task"] == "forecast"
            and (condition is None or r["corruption"] == condition) and (methods is None or r["method"] in methods)]


def _speed(records):
    return [r for r in records if r["task"] == "speed"]


def _training_lines(training: dict) -> str:
    return (f"{training.get('iterations', '?')} steps at batch {training.get('batch_size', '?')}, seed {training.get('seed', '?')}, "
            f"started from `{training.get('initialised_from')}`; wall time {training.get('wall_time_s', 0) / 60:.1f} min on "
            f"{training.get('machine', '?')}")


def tcd_card(forecast, command: str) -> str:
    config = json.loads((ROOT / "cmu25-tcd" / "config.json").read_text())
    training = config["training"]
    conditions = list(dict.fromkeys(r["corruption"] for r in _scores(forecast)))
    per_condition = []
    for condition in conditions:
        label = "tcd" if condition == "clean" else "tcd (reads the corrupted input)"
        for method in (label, "repairer + tcd"):
            for r in _scores(forecast, condition, {method}):
                per_condition.append({**r, "method": f"{condition}: {method}"})
    clean_rows = _scores(forecast, "clean", {"zero-velocity", "constant-velocity", "mlp", "tcd", "tcd oracle best-of-5"})
    speed = [r for r in _speed(forecast) if r["method"].startswith("tcd") or r["method"] in ("zero-velocity", "mlp")]
    tcd_ms = next(r["value"] for r in speed if r["method"].startswith("tcd"))
    return f"""# cmu25-tcd

> MPJPE {_value(forecast, 'tcd', 'clean'):.1f} mm at 1000 ms on clean P1 input (zero-velocity {_value(forecast, 'zero-velocity', 'clean'):.1f}, constant velocity {_value(forecast, 'constant-velocity', 'clean'):.1f}); {_value(forecast, 'tcd (reads the corrupted input)', 'leg-arm'):.1f} mm reading leg-arm occluded input; {tcd_ms:.0f} ms per 5-sample forecast on 2 CPU threads

Temporal cascaded diffusion for the `cmu25` skeleton at 25 fps: 50 observed frames in, 25 future
frames out (longer horizons autoregressively). The short-term block (a Repairer over 50 + 5 frames, the 5
always hidden in training) repairs the observation and predicts the first 5 future frames; the long-term
block (a Refiner-shaped network over 50 + 25 frames) predicts all 25 from the repaired observation and the
mean of the 5 short-term samples. Both saw every corruption pattern of PROTOCOLS.md during training, so
`TCD.forecast(observed, mask)` reads occluded and noisy observations directly. Deployable forecast: the
mean of 5 samples (DDIM, 5 steps).

## Training

- command: `{command}`
- data: CMU-Mocap train split only (protocol P1, 25 fps, cmu25); test files never seen
- short-term block: {_training_lines(training['short'])}
- long-term block: {_training_lines(training['long'])}
- weights: half precision, both blocks in one file, sha256 `{config.get('weights_sha256')}`

## Clean input (`posefix bench --task forecast`, P1 test windows, MPJPE mm)

The oracle row picks, per window, the sample closest to the ground truth: not usable at run time.

{markdown_table(clean_rows, 'method', 'metric')}

## Every corruption

`tcd (reads the corrupted input)` gets the occluded or noisy observation with its mask; `repairer + tcd`
gets the shipped Repairer's output instead.

{markdown_table(per_condition, 'method', 'metric')}

## Speed at batch 1 (2 threads, same run)

{markdown_table(speed, 'method', 'metric')}
"""


def refiner_card(forecast, tuned: list, command: str, tuned_commands: list[str]) -> str:
    config = json.loads((ROOT / "cmu25-refiner" / "config.json").read_text())
    training = config["training"]
    base = ("zero-velocity", "constant-velocity", "mlp")
    clean_rows = _scores(forecast, "clean", set(base) | {f"{p} + refiner" for p in base})
    conditions = [c for c in dict.fromkeys(r["corruption"] for r in _scores(forecast)) if c != "clean"]
    corrupted = []
    for condition in conditions:
        for method in [f"repairer + {p}{suffix}" for p in base for suffix in ("", " + refiner")]:
            corrupted += [{**r, "method": f"{condition}: {method}"} for r in _scores(forecast, condition, {method})]
    speed = [r for r in _speed(forecast) if r["method"].startswith("refiner")]
    ms = speed[0]["value"] if speed else float("nan")
    tuned_section = ""
    for records, tuned_command in zip(tuned, tuned_commands):
        name = next(r["method"] for r in _scores(records, "clean"))
        words = tuned_command.split()
        run = words[words.index("--out") + 1] if "--out" in words else f"runs/refiner-{name}"
        clean = _value(records, name, "clean")
        refined = _value(records, f"{name} + refiner", "clean")
        rows = _scores(records, "clean") + [r for r in _scores(records) if r["corruption"] == "leg-arm" and r["method"].startswith("repairer")]
        rows = [{**r, "method": f"{r['corruption']}: {r['method']}"} for r in rows]
        tuned_section += f"""
## Fine-tuned for {name} (the paper's "retrain it")

`{tuned_command}` starts from these weights and sees only `{name}`'s forecasts: {name} at 1000 ms on clean
input {clean:.1f} -> {refined:.1f} mm ({100 * (clean - refined) / clean:.1f}% lower). Its table, from
`posefix bench --task pipeline --predictor {name} --refiner {run}/final --corruption leg-arm`:

{markdown_table(rows, 'method', 'metric')}
"""
    return f"""# cmu25-refiner

> zero-velocity at 1000 ms: {_value(forecast, 'zero-velocity', 'clean'):.1f} -> {_value(forecast, 'zero-velocity + refiner', 'clean'):.1f} mm refined, constant velocity {_value(forecast, 'constant-velocity', 'clean'):.1f} -> {_value(forecast, 'constant-velocity + refiner', 'clean'):.1f}; {ms:.0f} ms per refinement on 2 CPU threads

A generic Refiner for the `cmu25` skeleton at 25 fps: the `post` stage of `Pipeline`. It takes the
(repaired) observation and any predictor's 25-frame forecast, noises the forecast to `strength`
{config['default_strength']} of the schedule and denoises it with the observation as condition (DDIM,
{config['default_steps']} steps, mean of {config['default_samples']} samples). Trained on forecasts from a
family: {', '.join(config['forecasts'])}.

## Training

- command: `{command}`
- data: CMU-Mocap train split only (protocol P1, 50 + 25 frames, 25 fps, cmu25); half the observations
  corrupted by a training pattern and filled by interpolation; test files never seen
- {_training_lines(training)}
- weights: half precision, sha256 `{config.get('weights_sha256')}`

## Clean input (`posefix bench --task forecast`, P1 test windows, MPJPE mm)

Oracle rows pick the sample closest to the ground truth per window: not usable at run time.

{markdown_table(clean_rows, 'method', 'metric')}

## After the Repairer, without and with the Refiner (Pre+ and Pre+Post)

{markdown_table(corrupted, 'method', 'metric')}
{tuned_section}
## Speed at batch 1 (2 threads, same run)

{markdown_table(speed, 'method', 'metric')}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--forecast", type=Path, required=True, help="JSON of `posefix bench --task forecast`")
    parser.add_argument("--tuned", type=Path, action="append", default=[],
                        help="JSON of the pipeline bench with a fine-tuned Refiner (repeat, with one --tuned-command each)")
    parser.add_argument("--tcd-command", required=True)
    parser.add_argument("--refiner-command", required=True)
    parser.add_argument("--tuned-command", action="append", default=[])
    args = parser.parse_args()
    forecast = json.loads(args.forecast.read_text())
    if len(args.tuned) != len(args.tuned_command):
        parser.error("give one --tuned-command for each --tuned")
    tuned = [json.loads(path.read_text()) for path in args.tuned]
    (ROOT / "cmu25-tcd" / "CARD.md").write_text(tcd_card(forecast, args.tcd_command))
    (ROOT / "cmu25-refiner" / "CARD.md").write_text(refiner_card(forecast, tuned, args.refiner_command, args.tuned_command))
    print("wrote pretrained/cmu25-tcd/CARD.md and pretrained/cmu25-refiner/CARD.md")


if __name__ == "__main__":
    main()
