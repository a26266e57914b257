"""Write the CARD.md of a forecaster folder from `posefix bench --task forecast` JSON (and optionally
`--task pipeline` JSON; without it the forecaster's own rows of the forecast benchmark are used).

    python scripts/write_forecaster_card.py pretrained/cmu25-mlp --forecast runs/forecast.json \
        [--pipeline runs/pipeline.json] --command "posefix train forecaster ..."
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from posefix.cards import markdown_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--forecast", type=Path, required=True)
    parser.add_argument("--pipeline", type=Path)
    parser.add_argument("--name", default="mlp", help="the forecaster's name in the benchmark rows")
    parser.add_argument("--command", required=True)
    args = parser.parse_args()
    config = json.loads((args.folder / "config.json").read_text())
    forecast = [r for r in json.loads(args.forecast.read_text()) if r["task"] == "forecast" and r["kind"] != "timing"]
    if args.pipeline:
        pipeline = [r for r in json.loads(args.pipeline.read_text()) if r["task"] == "forecast" and r["kind"] != "timing"]
    else:
        own = (args.name, f"{args.name} + refiner")
        pipeline = [r for r in forecast if r["method"] in own or any(r["method"].endswith(f" + {m}") for m in own)]
    training = config.get("training", {})
    clean = list({(r["method"], r["metric"]): r for r in forecast + pipeline if r["corruption"] == "clean"}.values())
    at_1s = {r["method"]: r["value"] for r in clean if r["metric"] == "1000 ms"}
    name = next(r["method"] for r in pipeline if r["corruption"] == "clean")
    sections = []
    for condition in dict.fromkeys(r["corruption"] for r in pipeline):
        rows = [r for r in pipeline if r["corruption"] == condition]
        sections.append(f"Input: {condition}\n\n{markdown_table(rows, 'method', 'metric')}")
    card = f"""# {args.folder.name}

> MPJPE {at_1s[name]:.1f} mm at 1000 ms on clean P1 input (constant velocity {at_1s.get('constant-velocity', float('nan')):.1f}, zero-velocity {at_1s.get('zero-velocity', float('nan')):.1f})

A small clean-room forecaster: the last {config['observed']} frames, relative to the last one, go to the DCT
domain; {config['depth']} residual blocks mix along coefficients and joint features (width {config['width']}); a linear
head gives {config['future']} future frames as offsets from the last pose (longer horizons are autoregressive).
It was trained on clean windows only, so it stands in for a typical frozen forecaster.

## Training

- command: `{args.command}`
- data: {training.get('data', '?')}
- {training.get('iterations', '?')} steps at batch {training.get('batch_size', '?')}, seed {training.get('seed', '?')};
  wall time {training.get('wall_time_s', 0) / 60:.1f} min on {training.get('machine', '?')}
- weights: half precision, sha256 `{config.get('weights_sha256')}`

## Forecasting on clean input (`posefix bench --task forecast`, P1 test windows, MPJPE mm)

{markdown_table(clean, 'method', 'metric')}

## The pipeline table (the `mlp` rows of `posefix bench --task forecast`; `--task pipeline --predictor mlp` gives the same)

Raw rows give the model the occluded observation with missing joints at 0 (what a model that cannot
read NaN gets); the other rows repair the observation first, and `+ refiner` rows refine the forecast
with the shipped generic Refiner.

""" + "\n\n".join(sections) + "\n"
    (args.folder / "CARD.md").write_text(card)
    print(f"wrote {args.folder / 'CARD.md'}")


if __name__ == "__main__":
    main()
