"""Model cards written from what the package records: a model folder's config and provenance.json (the
recipe run that made it) and the benchmark's JSON records. Nothing in a card is typed in by hand.

    posefix bench --task repair --json runs/repair.json
    posefix bench --task speed --json runs/speed.json
    posefix card runs/cmu25-repairer/final --repair runs/repair.json --speed runs/speed.json
"""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

from posefix.io.atomic import atomic_write
from posefix.train.recipe import PROVENANCE


def markdown_table(records: list[dict], rows: str, columns: str, fmt: str = "{:.1f}") -> str:
    column_keys = list(dict.fromkeys(r[columns] for r in records))
    if all(re.fullmatch(r"\d+ ms", str(c)) for c in column_keys):
        column_keys.sort(key=lambda c: int(c.split()[0]))  # horizons in time order, whichever row names them first
    row_keys = list(dict.fromkeys(r[rows] for r in records))
    cells = {(r[rows], r[columns]): r["value"] for r in records}
    lines = ["| " + " | ".join([rows] + column_keys) + " |", "|" + "---|" * (len(column_keys) + 1)]
    for row in row_keys:
        values = [fmt.format(cells[(row, c)]) if (row, c) in cells else "-" for c in column_keys]
        lines.append("| " + " | ".join([row] + values) + " |")
    return "\n".join(lines)


# What a card says of each stage's task, from its resolved config.
def _stage_summary(stage: dict, machine: dict, ran_precision: str | None = None) -> str:
    """``ran_precision``: the precision the training itself recorded, where the model's training record has it."""
    c = stage["config"]
    if stage["task"] == "train-repairer":
        net = f"`{c['network']}` network, depth {c['depth'] or 8}, width {c['width']}"
        if c.get("precision") == "bfloat16":  # older runs did not record the CPU's bfloat16; they ran on one that had it
            fell_back = ran_precision == "float32" if ran_precision else machine.get("native_bfloat16") is False
            net += (", float32 forward pass (bfloat16 asked for; this CPU has no bfloat16 arithmetic)"
                    if fell_back else ", bfloat16 forward pass")
        start = f"from `{Path(c['init']).name}`" if c.get("init") else "from random weights"
        steps = f"diffusion steps {c['min_step']}-49" if c["min_step"] else "every diffusion step"
        return (f"{c['iterations']} steps at batch {c['batch_size']} {start}, {net}, lr {c['lr']:g} (warm-up {c['warmup']}, "
                f"cosine), EMA {c['ema']:g}, {steps}, seed {c['seed']}; patterns drawn: {_mix(c['patterns'])}; playback "
                f"speeds {', '.join(f'{v:g}' for v in c['speeds'])}; held out: {', '.join(c['held_out']) or 'none'}")
    if stage["task"] == "choose-sampler":
        return (f"DDIM steps x samples chosen among {', '.join(f'{a}x{b}' for a, b in c['samplers'])} on {c['windows']} "
                "train-split windows (table below)")
    if stage["task"] == "fit-end-correction":
        return (f"closed-form fit on the model's own repairs of train-split windows (speeds "
                f"{', '.join(f'{v:g}' for v in c['speeds'])}, seed {c['seed']})")
    keys = ("iterations", "short_iterations", "long_iterations", "batch_size", "lr", "seed", "init")
    return ", ".join(f"{k} {c[k]}" for k in keys if k in c and c[k] is not None)


def _mix(patterns: list[str]) -> str:
    return ", ".join(f"{p} {patterns.count(p)} in {len(patterns)}" for p in dict.fromkeys(patterns))


def _cpu_name(machine: dict) -> str:
    """The CPU's name and vector units, as far as the run recorded them (older runs recorded neither)."""
    known = [machine.get("processor"), machine.get("cpu_capability")]
    if machine.get("native_bfloat16") is not None:
        known.append("bfloat16 arithmetic" if machine["native_bfloat16"] else "no bfloat16 arithmetic")
    return ", ".join(k for k in known if k)


def _cpu_text(machine: dict) -> str:
    name = _cpu_name(machine)
    return f" ({name})" if name else ""


def training_section(folder: Path, config: dict) -> str:
    """The card's training section from provenance.json: the one command, every stage, times, data, code."""
    provenance = json.loads((folder / PROVENANCE).read_text())
    machine = provenance["machine"]
    code = provenance["code"]
    files = {name for listed in provenance["data"].values() for name in listed}
    held_out = {h for s in provenance["stages"] for h in s["config"].get("held_out") or []}
    overrides = f" with overrides {', '.join(provenance['overrides'])}" if provenance["overrides"] else ""
    # A stage kept from an earlier run (--resume) may have run elsewhere: its own machine where it recorded one.
    ran_precision = config.get("training", {}).get("precision")
    stages = "\n".join(f"  {i}. `{s['name']}` ({s['task']}, {s['wall_time_s'] / 60:.1f} min): "
                       f"{_stage_summary(s, s.get('machine', machine), ran_precision)}"
                       for i, s in enumerate(provenance["stages"], 1))
    parents = "".join(f"\n- parent: `{name}`, weights sha256 `{sha}`" for name, sha in provenance["parents"].items())
    commit = f", commit {code['git_commit'][:10]}{' (uncommitted changes)' if code.get('git_dirty') else ''}" if code.get("git_commit") else ""
    at_end = provenance.get("checkout_at_end", {})
    if at_end.get("git_commit") and at_end["git_commit"] != code.get("git_commit"):
        commit += f"; the checkout moved to {at_end['git_commit'][:10]} during the run, the stages ran the code they started with"
    elif at_end.get("git_dirty") and not code.get("git_dirty"):
        commit += "; the checkout had uncommitted changes by the end of the run, the stages ran the code they started with"
    # A resumed run keeps the stages done earlier: say which code, threads and machine each ran with.
    ran = [(s.get("code", {}).get("git_commit", "")[:10], s["config"].get("threads"),
            _cpu_name(s["machine"]) if "machine" in s else None) for s in provenance["stages"]]
    elsewhere = len({where for _, _, where in ran}) > 1
    if len(set(ran)) > 1:
        parts, first = [], 1
        for (sha, threads, where), group in itertools.groupby(ran):
            last = first + len(list(group)) - 1
            which = f"stage {first}" if first == last else f"stages {first}-{last}"
            said = [f"{threads} thread{'s' if threads != 1 else ''}"] if threads else []
            if elsewhere:  # stages ran on other machines, or older records name none: say each one's
                said.append(f"on {where}" if where else "its machine not recorded")
            parts.append(f"{which} at {sha or 'an unknown commit'}{' (' + '; '.join(said) + ')' if said else ''}")
            first = last + 1
        commit += "; resumed: " + ", ".join(parts)
    from posefix.io.dataset import dataset_of

    dataset = dataset_of(config["skeleton"])
    splits = f"train split and its {dataset.validation} split" if dataset.validation else "train split"
    return f"""## Training

- command: `posefix train --recipe {provenance['recipe']} --out runs/{provenance['recipe']}`{overrides}
  (recipe sha256 `{provenance['recipe_sha256'][:16]}...`; every stage's resolved settings are in `provenance.json`)
- stages:
{stages}
- wall time {provenance['wall_time_s'] / 60:.1f} min in all{', the run that finished it' if elsewhere else ''} on {machine['machine']}{_cpu_text(machine)}, {machine['cpus']} CPUs,
  {machine['torch_threads']} torch thread{'s' if machine['torch_threads'] != 1 else ''} (torch {machine['torch']}, posefix {code['posefix']}{commit})
- data: {dataset.title} {splits}, {len(files)} files (sha256 of each in `provenance.json`), {len(held_out)} train files
  held out of training for validation; test files never seen{parents}
- weights: half precision, sha256 `{config.get('weights_sha256')}`
"""


def _licence_section(skeleton: str) -> str:
    from posefix.io.dataset import dataset_of

    dataset = dataset_of(skeleton)
    return f"""
## Data licence

Trained on {dataset.title}. {dataset.licence}. The weights are shipped for research use under the data's terms.
"""


def _limits_section(limits: tuple[str, ...]) -> str:
    return "\n## Known limits\n\n" + "\n".join(f"- {limit}" for limit in limits) + "\n" if limits else ""


def write_repairer_card(folder: Path, repair: list[dict], speed: list[dict] | None = None, mirrored: list[dict] | None = None,
                        limits: tuple[str, ...] = (), ablation_run: list[dict] | None = None,
                        pipeline_ablation: list[dict] | None = None, stream: list[dict] | None = None) -> Path:
    """CARD.md of a Repairer folder from its config, its provenance and the benchmark's records. ``ablation_run``: the
    records of a separate `--ablate` run (e.g. on the quick subset), scored against its own full-model rows;
    ``pipeline_ablation``: those of `posefix bench --task pipeline --ablate` (the forecast at 80 ms from each repair);
    ``stream``: those of `posefix bench --task stream` (frame by frame, posefix.Stream)."""
    config = json.loads((folder / "config.json").read_text())
    source = ablation_run if ablation_run is not None else repair
    ablation = [r for r in source if r["metric"] == "r-ADE" and " without " in r["method"] and r["kind"] == "deployable"]
    baseline = [r for r in source if r["metric"] == "r-ADE" and r["method"] in ("repairer", "repairer (camera frame)")
                and r["kind"] == "deployable"]
    repair = [r for r in repair if " without " not in r["method"]]
    rade = [r for r in repair if r["metric"] == "r-ADE"]
    last_frame = [r for r in repair if r["metric"] == "r-ADE last frame"]
    observed = [r for r in repair if r["metric"] == "observed error"]
    value = {(r["method"], r["corruption"]): r["value"] for r in rade}
    speed = speed or []
    default = f"ddim {config['default_steps']} steps x {config['default_samples']} samples"
    default_ms = next((r["value"] for r in speed if r["method"] == default and r["metric"] == "ms/window @ batch 1"), float("nan"))
    # The reference with as many samples as the default where the run timed it (older runs timed one sample only).
    references = {r["method"]: r["value"] for r in speed if r["method"].startswith("reference")}
    reference_label = next((label for label in references if label.endswith(f" x {config['default_samples']})")),
                           next(iter(references), "reference"))
    reference_ms = references.get(reference_label, float("nan"))
    training = config.get("training", {})
    net = config["network"]
    headline = (f"> r-ADE {value[('repairer', 'random-joints-0.4')]:.1f} mm at random-joints-0.4 (linear interpolation "
                f"{value[('linear-interp', 'random-joints-0.4')]:.1f}, PCA {value[('pca', 'random-joints-0.4')]:.1f})"
                + (f"; {default_ms:.0f} ms per window on 2 CPU threads" if speed else "")
                + _stream_headline(stream or []))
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
    if mirrored:
        sides = [r for r in mirrored if r["metric"] == "r-ADE"]
        command = "posefix bench --task repair " + " ".join(f"--corruption {c}" for c in dict.fromkeys(r["corruption"] for r in sides))
        limbs = config.get("occluded_limbs") or []
        both = {"left_arm", "right_arm", "left_leg", "right_leg"} <= set(limbs)
        how = ("Training hid whole limbs on both sides of the body, so these windows are repaired as they are."
               if both else
               f"Training hid only the {' and the '.join(limb.replace('_', ' ') for limb in limbs or ['no limb'])}; a window "
               "missing more than twice as much on their mirror images is repaired as its mirror image (config "
               "`occluded_limbs`).")
        mirrored_text = f"""
## Occlusions on the other side of the body (`{command}`)

The protocol's whole-limb patterns hide the left arm and the right leg only; `leg-arm-mirrored` and
`structured-leg-mirrored` hide the right arm and the left leg instead. {how} r-ADE (mm):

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
"""
    limits = _limits_section(limits)
    speed_text = f"""## Steps versus error versus time (`posefix bench --task speed`)

2 CPU threads. r-ADE at random-joints-0.4 on all P1 test windows; the reference row is the seed
paper's network (12 layers, 64 channels, one token per coordinate, DDPM 50 steps), random weights,
timed in the same run: `{reference_label}` {reference_ms / default_ms:.0f}x slower than the default ({default}).

{markdown_table(speed, 'method', 'metric')}
""" if speed else ""
    ablation_text = ""
    if ablation:
        from posefix.models.repairer import INFERENCE_STEPS, RUNTIME_STEPS, run_order

        described = dict(INFERENCE_STEPS, **RUNTIME_STEPS)
        runtime = [step for step in RUNTIME_STEPS if any(f"without {step}" in r["method"] for r in ablation)]
        listed = run_order(config.get("inference", []), runtime)
        steps = "\n".join(f"- `{step}`: {described[step]}" for step in listed)
        ablation_text = f"""
## What each inference step buys (`posefix bench --task repair --ablate`)

The steps around the network, in the order they run (config `inference`):

{steps}

r-ADE (mm), deployable, with one step switched off at a time (a step that cannot act for this model has no row),
on {baseline[0]['n_windows'] if baseline else '?'} windows:

{markdown_table(baseline + ablation, 'method', 'corruption')}
"""
    forecasts = [r for r in pipeline_ablation or [] if r["metric"] == "80 ms" and r["kind"] == "deployable"
                 and r["method"].startswith("repairer") and r["corruption"] != "clean"]
    if forecasts:
        predictor = forecasts[0]["method"].rsplit(" + ", 1)[-1]
        ablation_text += f"""
The forecast that reads each repair (`posefix bench --task pipeline --ablate --predictor {predictor}`), MPJPE (mm) at
80 ms, on {forecasts[0]['n_windows']} windows:

{markdown_table(forecasts, 'method', 'corruption')}
"""
    uncertainty_text = ""
    within = [r for r in repair if r["metric"] == "within uncertainty" and r["method"] == "repairer"]
    calibration = config.get("uncertainty")
    if calibration or within:
        held = calibration.get("held_out_coverage", {}) if calibration else {}
        rows = [{"method": "held-out train files (fitted there)", "corruption": k, "value": v} for k, v in held.items()]
        rows += [{"method": "test windows: fraction within", "corruption": r["corruption"], "value": r["value"]} for r in within]
        rows += [{"method": "test windows: rank correlation", "corruption": r["corruption"], "value": r["value"]}
                 for r in repair if r["metric"] == "uncertainty rank correlation" and r["method"] == "repairer"]
        base = "the samples' spread (+ 1 mm)"
        if calibration and any(calibration.get(k) for k in ("speed_exponent", "span_exponent", "noise_exponent",
                                                             "joint_scales")):
            terms = [f"(the samples' spread + 1 mm)^{calibration.get('spread_exponent', 1.0):.2f}"]
            terms += [f"({quantity})^{calibration[key]:.2f}" for key, quantity in (
                ("speed_exponent", "1 + joint speed / 100 mm/s"), ("span_exponent", "1 + gap span in frames"),
                ("noise_exponent", "1 + noise level in mm")) if calibration.get(key)]
            if calibration.get("joint_scales"):
                scales = calibration["joint_scales"]
                terms.append(f"a scale per joint ({min(scales):.2f}-{max(scales):.2f})")
            base = " x ".join(terms)
        share = calibration.get("frame_share_weight") if calibration else None
        span_note = (f", the gap span taken x (1 + {share:g} x the share of its frame's joints missing)" if share else "")
        how = (f"the radius within which a repaired joint's true position lies with probability {calibration['coverage']:g}: "
               f"{base} times a factor by gap span and noise level{span_note}, fitted on "
               f"{calibration['fitted_on']} (rank correlation with the error there {calibration['rank_correlation']})"
               if calibration else "the spread of the samples (not calibrated)")
        uncertainty_text = f"""
## Uncertainty

The reported uncertainty is {how}. Fraction of the repaired joints whose error is within it, and its
rank correlation with the error:

{markdown_table(rows, 'method', 'corruption', '{:.2f}')}
"""
    sampler = training.get("sampler_choice")
    sampler_text = ""
    if sampler:
        rows = [{"method": f"{p}", "metric": k, "value": v} for p, scores in sampler.items() if isinstance(scores, dict)
                for k, v in scores.items()]
        skipped = sampler.get("not offered") or []
        not_offered = (f" Not offered, because they would call diffusion steps training never drew (config "
                       f"`trained_from_step` {config.get('trained_from_step', 0)}): {', '.join(skipped)}." if skipped else "")
        sampler_text = f"""
## Sampler choice (train-split windows, never the test split)

{sampler['how']}; chosen: {sampler['chosen']}.{not_offered} r-ADE (mm) by DDIM steps x samples:

{markdown_table(rows, 'method', 'metric', '{:.2f}')}
"""
    denoise_text = ""
    for metric, title in (("MPJPE", "MPJPE (mm) over every joint against the truth (the input row: its observed joints)"),
                          ("acceleration error", "Acceleration error (mm/frame^2) against the truth")):
        chosen = [r for r in repair if r["metric"] == metric]
        if chosen:
            denoise_text += f"\n{title}, noisy patterns, beside the smoothing baselines:\n\n{markdown_table(chosen, 'method', 'corruption')}\n"
    stream_text = _stream_section(stream or [])
    protocol = rade[0].get("protocol", "cmu25@25fps")
    windows_text = "P1 test windows" if protocol == "cmu25@25fps" else f"{protocol} test windows"
    licence_text = _licence_section(config["skeleton"])
    name = json.loads((folder / PROVENANCE).read_text())["recipe"]
    card = f"""# {name}

{headline}

A conditional-diffusion Repairer for the `{config['skeleton']}` skeleton at {config['fps']:g} fps over
{config['window']}-frame windows (longer sequences go through blended overlapping windows, shorter ones are
padded as missing). It diffuses the correction to {guess_text}, scaled by the span of
each gap, with a `{net['kind']}` denoiser ({net['depth']} layers, width {net['width']}); observed joints are kept
exactly unless `denoise=True` or a confidence below 1 is given. {rigid_text}

{training_section(folder, config)}
## Repair benchmark (`posefix bench --protocol {protocol} --task repair`, {windows_text}, {rade[0]['n_windows']} windows)

r-ADE (mm) on the joints missing in the input. Repairer rows are deployable: the mean of
5 samples from the default sampler. The oracle row picks the best sample per window with the ground truth
and is not usable at run time.

{markdown_table(rade, 'method', 'corruption')}
{last_frame_text}
Error (mm) on observed but noisy joints, before (input) and after repair:

{markdown_table(observed, 'method', 'corruption')}
{denoise_text}
{speed_text}{stream_text}
{uncertainty_text}{sampler_text}{ablation_text}{ends_text}{mirrored_text}{limits}{licence_text}"""
    atomic_write(folder / "CARD.md", lambda tmp: Path(tmp).write_text(card))
    return folder / "CARD.md"


PREDICTORS = ("zero-velocity", "constant-velocity", "mlp")  # the predictors of the forecast benchmark


STREAM_METHOD = "stream (1 sample)"  # the row of posefix.Stream's defaults in `posefix bench --task stream`


def _stream_headline(stream: list[dict]) -> str:
    # The slowest pattern's median: on some (missing-frames) most frames arrive whole and pass through unrepaired.
    ms = [r["value"] for r in stream if r["method"] == STREAM_METHOD and r["metric"] == "ms per frame (median)"]
    return f"; live, {max(ms):.1f} ms per pushed frame (median, slowest pattern) on 2 CPU threads" if ms else ""


def _stream_section(stream: list[dict]) -> str:
    """One table per stream played (rows: corruption, columns: metric), as `posefix bench --task stream` prints them."""
    if not stream:
        return ""
    tables = "\n\n".join(f"`{method}`:\n\n" + markdown_table([r for r in stream if r["method"] == method], "corruption",
                                                              "metric", "{:.2f}")
                          for method in dict.fromkeys(r["method"] for r in stream))
    return f"""
## Live repair (`posefix bench --protocol {stream[0]['protocol']} --task stream`, {stream[0]['n_windows']} windows)

`posefix.Stream` pushes each window's frames one at a time, at batch 1 on 2 CPU threads; each push repairs the
frames held (at most a window) and returns the newest frame, using no later one. `{STREAM_METHOD}` is the stream's
defaults, `offline settings` the model as it runs offline; any other model named is played beside it with the
stream's defaults. The offline r-ADE is of the offline repair of the same frames, which sees later frames too; the
newest frame is also scored once every stream played holds a full window, what a stream that has run a while returns.
A frame that arrives whole and exact comes back as it is, unrepaired: most of missing-frames' frames do (its median).

{tables}
"""


def _describe(config: dict) -> str:
    """What a forecasting model is, from its config."""
    where = f"the `{config['skeleton']}` skeleton at {config['fps']:g} fps"
    if config["kind"] == "forecaster":
        read = "the poses themselves" if config.get("pose_input") else "relative to the last one"
        return (f"A small forecaster for {where}: the last {config['observed']} frames, {read}, go to "
                f"the DCT domain; {config['depth']} residual blocks mix along coefficients and joint features (width "
                f"{config['width']}); a linear head gives {config['future']} future frames as offsets from the last pose "
                "(longer horizons are autoregressive)"
                + ("; the forecast is the mean of the observation's and its mirror image's (left and right swapped, "
                   "mirrored back)" if config.get("mirror_average") else "")
                + ". It was trained on clean windows only, so it stands in for a typical frozen forecaster.")
    if config["kind"] == "tcd":
        return (f"Temporal cascaded diffusion for {where}: {config['observed']} observed frames in, {config['future']} "
                f"future frames out (longer horizons autoregressively). The short-term block (a Repairer over "
                f"{config['observed']} + {config['short_frames']} frames, the last {config['short_frames']} always hidden) "
                "repairs the observation and predicts the first future frames; the long-term block (a Refiner-shaped "
                f"network over {config['observed']} + {config['future']} frames) predicts them all from the repaired "
                "observation and the short-term samples' mean. Both saw the corruption patterns in training, so "
                "`TCD.forecast(observed, mask)` reads occluded and noisy observations directly. Deployable forecast: "
                f"the mean of {config['default_samples']} samples.")
    return (f"A generic Refiner for {where}, the `post` stage of `Pipeline`: it takes the (repaired) observation and any "
            f"predictor's {config['future']}-frame forecast, noises the forecast to strength {config['default_strength']:g} "
            f"of the schedule and denoises it with the observation as condition (DDIM, {config['default_steps']} steps, "
            f"mean of {config['default_samples']} samples). Trained on forecasts from a family: "
            f"{', '.join(config['forecasts'])}.")


def _own(method: str, kind: str) -> bool:
    """Whether a benchmark row is one of the model's own (or the row it is compared with)."""
    if kind == "forecaster":  # its ablation rows ("mlp without mirror-average") are its own too
        method = re.sub(r" without [\w-]+$", "", method)
        return (method == "mlp" or method.endswith(" + mlp")) and "tcd" not in method
    method = re.sub(r"( oracle best-of-\d+| without horizon-blend| without tcd-gate)$", "", method)
    if kind == "tcd":  # not the Refiner's "... without tcd-gate" rows
        return "tcd" in re.sub(r" without [\w-]+", "", method)
    base = method.removesuffix(" + refiner")
    return base in PREDICTORS or any(base.endswith(f" + {p}") for p in PREDICTORS)


def _benchmark_frames(frames: int, fps: float) -> dict[int, str]:
    """Future frame index -> its benchmark horizon ("80 ms", ...), for the horizons within ``frames``."""
    from posefix.metrics import HORIZON_MS

    return {t: f"{ms} ms" for ms in HORIZON_MS for t in [round(ms * fps / 1000) - 1] if 0 <= t < frames}


def write_forecast_card(folder: Path, forecast: list[dict], limits: tuple[str, ...] = ()) -> Path:
    """CARD.md of a forecaster, TCD or Refiner folder from its config, its provenance and the records of
    `posefix bench --task forecast` run with this model shipped."""
    config = json.loads((folder / "config.json").read_text())
    kind = config["kind"]
    scored = [r for r in forecast if r["task"] == "forecast" and r["kind"] != "timing" and r["metric"].endswith(" ms")]
    at_1s = {r["method"]: r["value"] for r in scored if r["corruption"] == "clean" and r["metric"] == "1000 ms"}
    needed = {"forecaster": ["mlp"], "tcd": ["tcd"], "refiner": [f"{p} + refiner" for p in PREDICTORS if p in at_1s]}[kind]
    if not needed or any(name not in at_1s for name in needed):
        raise ValueError(f"the forecast records have no clean-input rows of {', '.join(needed) or 'a refined predictor'}; "
                         "run `posefix bench --task forecast` with this model shipped")
    published = [m for m in dict.fromkeys(r["method"] for r in scored if r["kind"] == "published") if m in at_1s]
    best = f"; {min(published, key=at_1s.get)} {min(at_1s[m] for m in published):.1f}" if published else ""
    if kind == "refiner":
        pairs = ", ".join(f"{p} {at_1s[p]:.1f} -> {at_1s[f'{p} + refiner']:.1f}" for p in PREDICTORS if p in at_1s)
        headline = f"> MPJPE at 1000 ms on clean input, refined: {pairs} mm"
    else:
        name = needed[0]
        baselines = ", ".join(f"{m} {at_1s[m]:.1f}" for m in ("zero-velocity", "constant-velocity") if m in at_1s)
        headline = f"> MPJPE {at_1s[name]:.1f} mm at 1000 ms on clean input ({baselines}{best})"
    # A Refiner with a TCD gate is measured against TCD as well: its clean row stands beside the refined ones.
    beside = {"tcd"} if kind == "refiner" and config.get("tcd_gate") else set()
    clean = [r for r in scored if r["corruption"] == "clean" and (r["kind"].startswith("published") or r["method"] in PREDICTORS
                                                                 or r["method"] in beside or _own(r["method"], kind))]
    deterministic = [r for r in clean if "oracle" not in r["kind"]]
    oracle = [r for r in clean if "oracle" in r["kind"]]
    own = [r for r in scored if r["corruption"] != "clean" and "oracle" not in r["kind"] and _own(r["method"], kind)]
    sections = [f"Input: {condition}\n\n{markdown_table([r for r in own if r['corruption'] == condition], 'method', 'metric')}"
                for condition in dict.fromkeys(r["corruption"] for r in own)]
    corrupted_text = ("""
## Corrupted observations (the same run)

Raw rows give a predictor the corrupted observation with missing joints at 0 (what a model that cannot read
NaN gets; TCD reads the mask itself); `repairer + ...` rows repair it first; `+ refiner` rows refine the
forecast as well.

""" + "\n\n".join(sections) + "\n") if sections else ""
    oracle_text = ("\nOracle best-of-N rows (the best sample per window, chosen with the ground truth; not usable at run "
                   f"time), kept apart from the rows above:\n\n{markdown_table(oracle, 'method', 'metric')}\n" if oracle else "")
    blend = config.get("horizon_blend")
    blend_text = ""
    if blend:
        fitted = config.get("training", {}).get("horizon_blend", {})
        shown = _benchmark_frames(len(blend), config["fps"])
        rows = [{"method": "share of the correction kept", "metric": shown[t], "value": blend[t]} for t in shown]
        rows += [{"method": f"{name}: error ratio (validation)", "metric": shown[t], "value": ratios[t]}
                 for name, ratios in fitted.get("error_ratio_by_frame", {}).items() for t in shown]
        blend_text = f"""
## Horizon blend (`without horizon-blend` rows: the same Refiner keeping all of its correction)

At each future frame the Refiner keeps a share of its correction: the share, of 0 to 1 in steps, whose worst
error ratio (refined / the predictor alone) over {', '.join(fitted.get('forecasts', []))} is lowest on
{fitted.get('fitted_on', 'validation windows')}. Shares and those ratios at the benchmark's horizons:

{markdown_table(rows, 'method', 'metric', '{:.2f}')}
"""
    gate = config.get("tcd_gate")
    gate_text = ""
    if gate:
        shown = _benchmark_frames(len(gate["shares"][0]), config["fps"])
        rows = [{"method": f"share, correction-size bin {b + 1} of {len(gate['shares'])}", "metric": shown[t],
                 "value": gate["shares"][b][t]} for b in range(len(gate["shares"])) for t in shown]
        rows += [{"method": f"bin edge {k + 1} (mm)", "metric": shown[t], "value": gate["edges"][k][t]}
                 for k in range(len(gate["edges"])) for t in shown]
        fitted = gate.get("fitted_on", {})
        rows += [{"method": f"{name}: error / the better of refined and TCD (validation)", "metric": shown[t], "value": ratios[t]}
                 for name, ratios in fitted.get("error_ratio_to_better_by_frame", {}).items() for t in shown]
        rows += [{"method": f"share for `{key}` when named", "metric": shown[t], "value": own[t]}
                 for key, own in gate.get("predictors", {}).items() for t in shown]
        rows += [{"method": f"{name} with its own shares: error / the better (validation)", "metric": shown[t], "value": ratios[t]}
                 for name, ratios in fitted.get("error_ratio_to_better_by_frame_own_shares", {}).items() for t in shown]
        gate_text = f"""
## TCD gate (`without tcd-gate` rows: the same Refiner without it)

Last, the refined forecast moves toward the forecast of TCD (`{gate['tcd']}`, weights sha256 `{gate['tcd_sha256'][:16]}...`)
by a share looked up per future frame from the size of the Refiner's whole correction of the forecast (before the
horizon blend; mean over joints, in bins): a forecast the Refiner would move far is likely a weak predictor's and
goes to TCD's, one it leaves nearly alone is kept or averaged with TCD's. The bins' shares, of 0 to 1 in steps, are
chosen together on {fitted.get('windows', 'validation windows')}: of the combinations that leave none of
{', '.join(fitted.get('forecasts', []))} worse than its refined forecast, the one whose worst predictor has the lowest
error relative to the better of the refined forecast and TCD's. A caller that names its predictor (a `Pipeline`
does, by `posefix.stages.predictor_key`) gets, for one of those predictors, shares of its own instead: at each
future frame the share with that predictor's lowest error there. Refining then costs a TCD forecast as well.

{markdown_table(rows, 'method', 'metric', '{:.2f}')}
"""
    speed = [r for r in forecast if r["task"] == "speed"]
    speed_text = (f"\n## Speed at batch 1 (2 threads, the same run)\n\n{markdown_table(speed, 'method', 'metric')}\n"
                  if speed else "")
    protocol = scored[0].get("protocol", "cmu25@25fps")
    windows = next(r["n_windows"] for r in scored if r["corruption"] == "clean" and r["kind"] != "published")
    card = f"""# {json.loads((folder / PROVENANCE).read_text())["recipe"]}

{headline}

{_describe(config)}

{training_section(folder, config)}
## Forecasting on clean input (`posefix bench --protocol {protocol} --task forecast`, {windows} test windows)

MPJPE (mm) per horizon. Published rows are the papers' own numbers, averaged over the same actions; the other
rows ran in the same command.

{markdown_table(deterministic, 'method', 'metric')}
{oracle_text}{blend_text}{gate_text}{corrupted_text}{speed_text}{_limits_section(limits)}{_licence_section(config['skeleton'])}"""
    atomic_write(folder / "CARD.md", lambda tmp: Path(tmp).write_text(card))
    return folder / "CARD.md"
