"""Write a model folder's CARD.md from its config and the benchmark's JSON records.

    posefix bench --task repair --json runs/repair.json
    posefix bench --task speed --json runs/speed.json
    python scripts/write_card.py pretrained/cmu25-repairer --repair runs/repair.json --speed runs/speed.json \
        [--mirrored runs/repair-mirrored.json] --command "posefix train repairer ..."

Every number in the card comes from those records; nothing is typed in by hand.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def markdown_table(records: list[dict], rows: str, columns: str, fmt: str = "{:.1f}") -> str:
    column_keys = list(dict.fromkeys(r[columns] for r in records))
    row_keys = list(dict.fromkeys(r[rows] for r in records))
    cells = {(r[rows], r[columns]): r["value"] for r in records}
    lines = ["| " + " | ".join([rows] + column_keys) + " |", "|" + "---|" * (len(column_keys) + 1)]
    for row in row_keys:
        values = [fmt.format(cells[(row, c)]) if (row, c) in cells else "-" for c in column_keys]
        lines.append("| " + " | ".join([row] + values) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", type=Path)
    parser.add_argument("--repair", type=Path, required=True, help="JSON of `posefix bench --task repair`")
    parser.add_argument("--speed", type=Path, required=True, help="JSON of `posefix bench --task speed`")
    parser.add_argument("--mirrored", type=Path, help="JSON of `posefix bench --task repair` with the mirrored patterns")
    parser.add_argument("--command", required=True, help="the exact training command(s)")
    parser.add_argument("--ends-command", default="", help="the exact command that fitted the end correction, if any")
    parser.add_argument("--note", default="", help="anything else about how the weights were made")
    parser.add_argument("--limit", action="append", default=[], help="a known limit (repeat the option)")
    args = parser.parse_args()

    config = json.loads((args.folder / "config.json").read_text())
    repair = json.loads(args.repair.read_text())
    speed = json.loads(args.speed.read_text())
    rade = [r for r in repair if r["metric"] == "r-ADE"]
    last_frame = [r for r in repair if r["metric"] == "r-ADE last frame"]
    observed = [r for r in repair if r["metric"] == "observed error"]
    value = {(r["method"], r["corruption"]): r["value"] for r in rade}
    default = f"ddim {config['default_steps']} steps x {config['default_samples']} samples"
    default_ms = next((r["value"] for r in speed if r["method"] == default and r["metric"] == "ms/window @ batch 1"), float("nan"))
    reference_ms = next((r["value"] for r in speed if r["method"].startswith("reference")), float("nan"))
    training = config.get("training", {})
    net = config["network"]
    headline = (f"> r-ADE {value[('repairer', 'random-joints-0.4')]:.1f} mm at random-joints-0.4 (linear interpolation "
                f"{value[('linear-interp', 'random-joints-0.4')]:.1f}, PCA {value[('pca', 'random-joints-0.4')]:.1f}); "
                f"{default_ms:.0f} ms per window on 2 CPU threads")
    rigid = config.get("rigid")
    rigid_text = (f"The repaired joints are then moved onto the skeleton's rigid lengths, found in the training data: "
                  f"{len(rigid['pairs'])} joint pairs (bones and rigid bodies; their lengths measured on the input where "
                  f"both ends are seen exactly) and {len(rigid.get('sphere_joints', []))} joints at a fixed distance from a "
                  "fixed point of the root-relative body frame (the knees around the hips, the spine around the root)."
                  if rigid else "")
    last_frame_text = ("\nThe same, in the last frame of each window only: no later observation to go by, and the frame a "
                       "forecaster reads most.\n\n" + markdown_table(last_frame, "method", "corruption") + "\n"
                       if last_frame else "")
    edge = config.get("edge_decay")
    guess_text = ("a first guess (linear interpolation inside each gap; a gap at either end of the window continues the "
                  f"motion of the edge observation, damped by {edge:g} per frame)" if edge else "a linear-interpolation first guess")
    if config.get("rigid_guess") and rigid:
        guess_text += (" whose missing joints are first moved onto the rigid lengths below (so that a long gap at a "
                       "window's end starts near the body, not where a fast motion would carry it)")
    mirrored_text = ""
    if args.mirrored:
        sides = [r for r in json.loads(args.mirrored.read_text()) if r["metric"] == "r-ADE"]
        command = "posefix bench --task repair " + " ".join(f"--corruption {c}" for c in dict.fromkeys(r["corruption"] for r in sides))
        mirrored_text = f"""
## Occlusions on the other side of the body (`{command}`)

The protocol's whole-limb patterns hide the left arm and the right leg only, and so did training
(mirroring the motion does not move them); `leg-arm-mirrored` and `structured-leg-mirrored` hide the
right arm and the left leg instead. A window missing more than twice as much on those limbs as on
the {' and the '.join(limb.replace('_', ' ') for limb in config.get('occluded_limbs') or ['no limb'])} is repaired as its mirror image
(config `occluded_limbs`). r-ADE (mm):

{markdown_table(sides, 'method', 'corruption')}
"""
    ends, fitted = config.get("end_correction"), training.get("end_correction", {})
    ends_text = ""
    if ends:
        error = fitted.get("last_frame_error_mm", {})
        drawn = fitted.get("patterns", [])
        mix = ", ".join(f"{p} {drawn.count(p)} in {len(drawn)}" for p in dict.fromkeys(drawn))
        ends_text = f"""
## End correction

A forecaster reads the last frames of the observation most, and there the Repairer continues the motion of
the joints it cannot see. Its errors there are partly predictable: the missing joints of the last
{ends['frames']} frames of each window with exact observations are moved by a linear function of the window's
last {ends['context']} frames (every joint, relative to the last frame), fitted in closed form (ridge
{ends['ridge']:g}) on the Repairer's own repairs of {fitted.get('fitted_on', '?')}; patterns drawn:
{mix}. Joints hidden more than {ends['max_gap']} frames at the end, sequences with noisy observations and other
frame rates keep their repair. In-sample, the last-frame error of the missing joints went
{error.get('before', float('nan')):.2f} -> {error.get('after', float('nan')):.2f} mm.

- command: `{args.ends_command or '?'}`
"""
    limits = "\n## Known limits\n\n" + "\n".join(f"- {limit}" for limit in args.limit) + "\n" if args.limit else ""
    card = f"""# {args.folder.name}

{headline}

A conditional-diffusion Repairer for the `{config['skeleton']}` skeleton at {config['fps']:g} fps over
{config['window']}-frame windows (longer sequences go through blended overlapping windows, shorter ones are
padded as missing). It diffuses the correction to {guess_text}, scaled by the span of
each gap, with a `{net['kind']}` denoiser ({net['depth']} layers, width {net['width']}); observed joints are kept
exactly unless `denoise=True` or a confidence below 1 is given. {rigid_text}

## Training

- command: `{args.command}`
- data: {training.get('data', '?')}; test files never seen
- {training.get('iterations', '?')} steps at batch {training.get('batch_size', '?')}, seed {training.get('seed', '?')},
  {training.get('processes', 1)} process(es); wall time {training.get('wall_time_s', 0) / 60:.1f} min on {training.get('machine', '?')}
- weights: half precision, sha256 `{config.get('weights_sha256')}`
{('- ' + args.note) if args.note else ''}

## Repair benchmark (`posefix bench --task repair`, P1 test windows, {rade[0]['n_windows']} windows)

r-ADE (mm) on the joints missing in the input. Repairer rows are deployable: the mean of
5 samples from the default sampler. The oracle row picks the best sample per window with the ground truth
and is not usable at run time.

{markdown_table(rade, 'method', 'corruption')}
{last_frame_text}
Error (mm) on observed but noisy joints, before (input) and after repair:

{markdown_table(observed, 'method', 'corruption')}

## Steps versus error versus time (`posefix bench --task speed`)

2 CPU threads. r-ADE at random-joints-0.4 on all P1 test windows; the reference row is the seed
paper's network (12 layers, 64 channels, one token per coordinate, DDPM 50 steps), random weights,
timed in the same run: {reference_ms / default_ms:.0f}x slower than the default ({default}).

{markdown_table(speed, 'method', 'metric')}
{ends_text}{mirrored_text}{limits}"""
    (args.folder / "CARD.md").write_text(card)
    print(f"wrote {args.folder / 'CARD.md'}")


if __name__ == "__main__":
    main()
