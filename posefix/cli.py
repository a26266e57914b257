"""The ``posefix`` command line: thin commands over the library.

Every command exits 0 on success, 2 with a one-line reason on bad input, and
never writes over its input file.
"""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from pydantic import ValidationError
from rich.console import Console

from posefix.errors import PosefixError, PosefixInputError

try:  # typer vendors click from its 0.2x releases on; older ones use the click package
    from typer._click import ClickException
except ImportError:
    from click import ClickException

app = typer.Typer(
    help="posefix: repair occluded, noisy 3D pose sequences and make frozen forecasters robust to them.\n\n"
    "Files are .npz with 'positions' (T, J, 3) in mm (NaN = missing), optional 'mask', 'confidence', "
    "'fps' and 'skeleton'. Run `posefix demo` for a tour on a bundled sample.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
train_app = typer.Typer(help="Train the models posefix ships, on their data set's train split: a whole recipe "
                        "(`posefix train --recipe cmu25-repairer --out runs/r`), or one step of one (on CMU-Mocap).")
app.add_typer(train_app, name="train")
# Wide tables when the output is a file or a pipe (rich would cut them to 80 columns).
console = Console(width=None if sys.stdout.isatty() else 200)
err_console = Console(stderr=True, soft_wrap=True)


SEED_MAX = 2**63 - 1  # what torch and numpy accept as a seed
FPS_HELP = "Frame rate of SOURCE, for a file that does not store one (a stored one must agree)."
SKELETON_HELP = "Skeleton of SOURCE (cmu38, cmu25, h36m32, h36m22, h36m17), for a file that does not store one."


def _load(source: Path, fps: float | None, skeleton: str | None):
    from posefix.io import load

    if skeleton is not None:
        from posefix import skeletons

        skeletons.get(skeleton)
    return load(source, fps=fps, skeleton=skeleton)


def _provenance(sequence) -> np.ndarray:
    """Which joints were truly observed: a repaired file keeps it in 'observed_mask', others in their mask."""
    return sequence.extras.get("observed_mask", sequence.mask)


def _default_output(source: Path, tag: str) -> Path:
    name = source.name[:-4] if source.name.endswith(".npz") else source.stem
    return source.with_name(f"{name}.{tag}.npz")


@app.command()
def convert(
    source: Path = typer.Argument(..., help="CMU (117 columns) or Human3.6M (99 columns) exp-map text file, a BVH file, "
                                  "3D pose estimator keypoints: .npy / .npz / .json of (frames, joints, 3), or (frames, joints, 4) "
                                  "with a confidence in [0, 1] last; or, with -o OUT.bvh, a complete posefix .npz to export."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output .npz (default: SOURCE with .npz), or .bvh to "
                                          "export a posefix .npz as a BVH rotation hierarchy."),
    fps: Optional[float] = typer.Option(None, help="Exp-map and BVH files: the rate to resample to (default 25; CMU files are "
                                        "120 Hz, Human3.6M 50 Hz, a BVH says its own). Keypoints: the rate they were recorded "
                                        "at, when the file does not say."),
    skeleton: Optional[str] = typer.Option(None, help="Exp-map files: joint subset, cmu38/cmu25 or h36m32/h36m22/h36m17 "
                                           "(default cmu25 / h36m22). A CMU BVH: cmu38 or cmu25 (default cmu25); other BVH "
                                           "skeletons keep their own joints. Keypoints are always written as h36m17."),
    format: Optional[str] = typer.Option(None, "--format", help="Exp-map files: cmu or h36m; recognised from the column count when left out."),
    layout: Optional[str] = typer.Option(None, "--from", help="Keypoints: their joint layout, h36m17 (the order VideoPose3D, "
                                         "MotionBERT and mmpose write) or mediapipe33 (BlazePose world landmarks); "
                                         "recognised from the joint count when left out."),
    units: Optional[str] = typer.Option(None, help="Keypoints: m, cm, mm, or normalised (MotionBERT's image units, scaled "
                                        "to Human3.6M's mean leg length); recognised from the leg length when left out. "
                                        "BVH: mm, cm, m, inch or asf (CMU's 1/0.45 inch); recognised from the bone lengths."),
    up: Optional[str] = typer.Option(None, help="Keypoints: y (y up), -y (y down, camera axes) or z (z up, world axes); "
                                     "recognised from the pelvis-to-head direction when left out."),
    swap_sides: bool = typer.Option(False, "--swap-sides", help="Keypoints: swap the left and right labels (a frequent "
                                    "mistake in joint mappings; the conversion says when the knees bend backwards)."),
):
    """Convert an exp-map text file or 3D pose estimator keypoints to canonical positions (mm, root-relative, y up).

    Keypoints keep their root trajectory in 'root_mm' and their confidences in 'confidence'; every assumption
    made (layout, units, axes) is printed, and left/right labels that look swapped are reported.
    """
    from posefix.io import read_expmap, save
    from posefix.validate import check_fps

    if output is not None and output.suffix.lower() == ".bvh":
        _export_bvh(source, output, fps, skeleton)
        return
    if source.suffix.lower() == ".bvh":
        _convert_bvh(source, output, fps, skeleton, units)
        return
    if source.suffix.lower() in (".npy", ".npz", ".json"):
        _convert_keypoints(source, output, fps, layout, units, up, swap_sides)
        return
    if format not in (None, "cmu", "h36m"):
        raise PosefixInputError(f"--format must be cmu or h36m, got {format!r}")
    fps = check_fps(25.0 if fps is None else fps, "--fps")
    sequence = read_expmap(source, fps=fps, skeleton=skeleton, format=format)
    output = output or source.with_suffix(".npz")
    save(output, sequence, source=source)
    console.print(f"wrote {output}: {sequence.num_frames} frames at {fps:g} fps, skeleton {sequence.skeleton}")


def _convert_bvh(source: Path, output, fps, skeleton, units) -> None:
    from posefix import skeletons
    from posefix.io import save
    from posefix.io.bvh import UNITS_MM, cmu_positions, detect_units, is_cmu, read_bvh
    from posefix.io.npz import atomic_savez
    from posefix.io.resample import resample
    from posefix.sequence import Sequence
    from posefix.validate import check_fps

    if units is not None and units not in UNITS_MM:
        raise PosefixInputError(f"--units for a BVH file must be one of {', '.join(UNITS_MM)}, got {units!r}")
    motion = read_bvh(source)
    rate = check_fps(25.0 if fps is None else fps, "--fps")
    output = output or source.with_suffix(".npz")
    if output.suffix != ".npz":
        raise PosefixInputError(f"{output}: the output is a .npz (or .bvh to export a posefix .npz)")
    cmu = is_cmu(motion)
    if cmu:
        skeleton = skeleton or "cmu25"
        if skeletons.get(skeleton).full != "cmu38":
            raise PosefixInputError(f"{source} is a CMU BVH: --skeleton must be cmu38 or cmu25, got {skeleton!r}")
        reference = np.linalg.norm(np.asarray(skeletons.get("cmu38").offsets_mm), axis=-1)
    elif skeleton is not None:
        raise PosefixInputError(f"{source}: its joints ({', '.join(motion.joint_names[:4])}, ...) are not the CMU "
                                f"conversion's, so it cannot be read as {skeleton!r}; leave --skeleton out to keep its own joints")
    else:
        reference = np.linalg.norm(np.asarray(skeletons.get("h36m32").offsets_mm), axis=-1)  # a human's bones
    if units is None:
        units, note = detect_units(motion, float(reference[reference > 0].mean()))
        err_console.print(f"[yellow]note:[/yellow] {note}", highlight=False)
    scale = UNITS_MM[units]
    if cmu:
        from scipy.spatial.transform import Slerp

        from posefix.io.resample import resample_times

        positions, root = cmu_positions(motion, scale)
        positions, _ = resample(positions, motion.fps, rate)
        root, _ = resample(root, motion.fps, rate)
        times = resample_times(len(motion.positions), motion.fps, rate)
        turns = Slerp(np.arange(len(motion.positions)), motion.root_rotations)(times)
        sequence = Sequence(positions=positions[:, list(skeletons.get(skeleton).full_indices)], fps=rate, skeleton=skeleton)
        save(output, sequence, source=source, root_mm=root, root_rotation=turns.as_quat().astype(np.float32))
        console.print(f"wrote {output}: {sequence.num_frames} frames at {rate:g} fps, skeleton {skeleton} "
                      f"(from {motion.fps:g} Hz; root translation and rotation dropped as the protocol does, kept in "
                      "'root_mm' and 'root_rotation' for the export)", highlight=False)
        return
    positions, _ = resample(motion.positions * scale, motion.fps, rate)
    atomic_savez(output, {"positions": positions.astype(np.float32), "joint_names": np.array(motion.joint_names),
                          "parents": np.array(motion.parents), "fps": np.array(rate)}, source=source)
    console.print(f"wrote {output}: {len(positions)} frames at {rate:g} fps, {len(motion.joint_names)} joints of the "
                  "file's own skeleton (mm, the file's axes; posefix's models need cmu or h36m joints)", highlight=False)


def _export_bvh(source: Path, output: Path, fps, skeleton) -> None:
    from scipy.spatial.transform import Rotation

    from posefix.io.bvh import write_bvh

    sequence = _load(source, fps, skeleton)
    if not sequence.mask.all():
        missing = int((~sequence.mask).sum())
        raise PosefixInputError(f"{source}: {missing} joints are missing; BVH needs every joint in every frame: "
                                f"repair it first (posefix repair {source})")
    frames = sequence.num_frames
    root = sequence.extras.get("root_mm")
    turns = sequence.extras.get("root_rotation")  # what a conversion removed: x, y, z, w quaternions
    write_bvh(output, sequence.positions, sequence.skeleton, sequence.fps,
              root_mm=root if root is not None and root.shape == (frames, 3) else None,
              root_rotation=Rotation.from_quat(turns) if turns is not None and turns.shape == (frames, 4) else None)
    console.print(f"wrote {output}: {sequence.num_frames} frames at {sequence.fps:g} fps, {sequence.skeleton} as a BVH "
                  "hierarchy in mm, y up (the twist of each bone about its axis is not in positions, so it is left out)",
                  highlight=False)


def _convert_keypoints(source, output, fps, layout, units, up, swap_sides) -> None:
    from posefix.io import save
    from posefix.io.keypoints import read_keypoints, to_canonical
    from posefix.sequence import Sequence
    from posefix.validate import check_fps

    keypoints = read_keypoints(source)
    rate = fps if fps is not None else keypoints.fps
    if rate is None:
        raise PosefixInputError(f"{source} does not say its frame rate; pass --fps (the rate the video or stream ran at)")
    canonical = to_canonical(keypoints, layout=layout, units=units, up=up, swap_sides=swap_sides)
    sequence = Sequence(positions=canonical.positions, fps=check_fps(rate, "--fps"), skeleton="h36m17",
                        mask=canonical.mask, confidence=canonical.confidence)
    output = output or source.with_suffix(".npz")
    if output.suffix != ".npz":
        raise PosefixInputError(f"{output}: the output is a .npz")
    save(output, sequence, source=source, root_mm=canonical.root_mm)
    for note in canonical.notes:
        err_console.print(f"[yellow]note:[/yellow] {note}", highlight=False)
    missing = int((~canonical.mask).sum())
    console.print(f"wrote {output}: {sequence.num_frames} frames at {rate:g} fps, h36m17, {missing} joints missing",
                  highlight=False)


@app.command("corrupt")
def corrupt_command(
    source: Path = typer.Argument(..., help="A complete .npz sequence."),
    pattern: str = typer.Option(..., "--pattern", "-p", help="random-joints-P (each joint of each frame missing with "
                                 "probability P), leg-arm (left-arm and right-leg joints missing with probability 0.4), "
                                 "structured-leg (the right leg missing for 10 consecutive frames), missing-frames (20% of "
                                 "the frames, consecutive), gauss-SIGMA (noise of SIGMA mm, half the leg joints missing) or "
                                 "estimator (correlated noise of about 50 mm, outlier jumps, drop-outs); leg-arm-mirrored and "
                                 "structured-leg-mirrored hide the other side."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output .npz (default: SOURCE.corrupted.npz)."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of the random draws (0 or more)."),
    fps: Optional[float] = typer.Option(None, help=FPS_HELP),
    skeleton: Optional[str] = typer.Option(None, help=SKELETON_HELP),
):
    """Apply one of the benchmark's seeded occlusion/noise patterns to a clean sequence."""
    from posefix.corrupt import corrupt
    from posefix.io import save
    from posefix.validate import check_seed

    seed = check_seed(seed)
    sequence = _load(source, fps, skeleton)
    if not sequence.mask.all():
        raise PosefixInputError(f"{source}: already has missing joints; corrupt a complete sequence")
    corrupted = corrupt(sequence.positions, pattern, seed, sequence.skeleton)
    output = output or _default_output(source, "corrupted")
    save(output, sequence.with_positions(corrupted.positions, corrupted.mask), source=source)
    console.print(f"wrote {output}: {pattern}, {100 * (1 - corrupted.mask.mean()):.1f}% of joints missing")


class RepairMethod(str, Enum):
    repairer = "repairer"
    linear = "linear"
    pca = "pca"
    savitzky_golay = "savitzky-golay"
    one_euro = "one-euro"


def _repair_stage(method: RepairMethod, model: str):
    from posefix.baselines import LinearInterpolation, PCACompletion
    from posefix.models import Repairer

    if method == RepairMethod.linear:
        return LinearInterpolation()
    if method == RepairMethod.pca:
        return PCACompletion()
    if method in (RepairMethod.savitzky_golay, RepairMethod.one_euro):
        from posefix.smoothing import OneEuro, SavitzkyGolay

        return SavitzkyGolay() if method == RepairMethod.savitzky_golay else OneEuro()
    return Repairer.from_pretrained(model)


@app.command()
def repair(
    sources: Optional[list[Path]] = typer.Argument(None, help=".npz with missing joints (NaN or mask False); or several "
                                                   "files, folders (every .npz under them) or quoted glob patterns, with "
                                                   "-o OUTDIR. None with --stream."),
    stream: bool = typer.Option(False, "--stream", help="Read frames from standard input, one at a time (JSON lines: a "
                                "list of [x, y, z] or null per joint, or {\"positions\": ..., \"confidence\": ...}; or "
                                "successive .npy arrays of (joints, 3) with --stream-format npy), and write each repaired "
                                "frame to standard output at once, using no later frame."),
    stream_format: str = typer.Option("json", help="With --stream: json (JSON lines) or npy."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output .npz (default: SOURCE.repaired.npz); "
                                          "with several inputs or a folder, the output folder."),
    batch_files: int = typer.Option(16, min=1, help="With several inputs: files of one length and rate repaired in one call."),
    model: str = typer.Option("cmu25", "--model", help="Shipped model name (see `posefix models`) or a model folder; "
                              "with --stream a skeleton name plays its stream model (e.g. cmu25-stream-repairer) where "
                              "one is shipped."),
    method: RepairMethod = typer.Option(RepairMethod.repairer, help="repairer (diffusion), or a baseline: linear, pca, or a smoother for --denoise: "
                                        "savitzky-golay (window 7, order 2), one-euro (causal)."),
    steps: Optional[int] = typer.Option(None, help="Sampler steps: 50 = DDPM, fewer = DDIM (default: the model's)."),
    samples: Optional[int] = typer.Option(None, help="Samples averaged; their spread is the uncertainty."),
    denoise: bool = typer.Option(False, "--denoise", help="Let observed joints move too (noisy input from a pose estimator)."),
    drop_outliers: bool = typer.Option(False, "--drop-outliers", help="Repair the observed joints flagged as outlier "
                                       "jumps as if they were missing (they are flagged either way)."),
    seed: Optional[int] = typer.Option(None, min=0, max=SEED_MAX, help="Seed for reproducible samples (0 or more)."),
    fps: Optional[float] = typer.Option(None, help=FPS_HELP),
    skeleton: Optional[str] = typer.Option(None, help=SKELETON_HELP),
):
    """Fill missing joints (and with --denoise clean noisy ones).

    Writes 'positions' (complete), 'observed_mask' (the observation mask used:
    False = repaired), 'outliers' (T, J: observed joints that jump off their track for a few frames, each
    listed with its distance on the terminal; posefix.outliers) and, for the diffusion Repairer,
    'uncertainty' (T, J) in mm.

    Many files: `posefix repair DIR -o OUTDIR` writes OUTDIR/<same relative path>.repaired.npz for every .npz
    under DIR, with a progress bar; outputs already there are skipped (rerun it after a crash), files that
    fail are listed at the end and make the exit status 2. Under `torchrun --nproc-per-node N -m posefix.cli
    repair ...` each process repairs every N-th file.
    """
    from posefix.io import save

    if stream:
        if sources:
            raise PosefixInputError("--stream reads standard input; leave out the input files")
        from posefix.hub import stream_model

        _repair_stream(_repair_stage(method, stream_model(model)), stream_format, fps, samples,
                       {"steps": steps, "denoise": denoise}, seed)
        return
    if not sources:
        raise PosefixInputError("name the file(s) to repair, or pass --stream to read frames from standard input")
    pattern = not sources[0].exists() and any(c in str(sources[0]) for c in "*?[")
    if len(sources) > 1 or sources[0].is_dir() or pattern:
        stage = _repair_stage(method, model)
        if not stage.denoises and denoise:
            raise PosefixInputError(f"--denoise needs a stage that cleans observed joints; --method {method.value} does not")
        _repair_many(sources, output, stage, {"steps": steps, "samples": samples, "denoise": denoise}, fps, skeleton,
                     seed, batch_files, drop_outliers)
        return
    source = sources[0]
    sequence = _load(source, fps, skeleton)
    stage = _repair_stage(method, model)
    if not stage.denoises and denoise:
        raise PosefixInputError(f"--denoise needs a stage that cleans observed joints; --method {method.value} does not")
    from posefix.outliers import find_outliers

    outliers = find_outliers(sequence.positions, sequence.mask)
    for line in outliers.reasons(sequence.skeleton, sequence.fps):
        err_console.print(f"outlier: {line}")
    used = sequence.mask & ~outliers.mask if drop_outliers else sequence.mask
    options = {"steps": steps, "samples": samples, "denoise": denoise, "skeleton": sequence.skeleton}
    result = stage.repair(sequence.positions, used, confidence=sequence.confidence, fps=sequence.fps, seed=seed,
                          **{key: value for key, value in options.items() if key in stage.options})
    output = output or _default_output(source, "repaired")
    extra = {"outliers": outliers.mask} if result.uncertainty is None else {"uncertainty": result.uncertainty,
                                                                             "outliers": outliers.mask}
    repaired = sequence.with_positions(result.positions, np.ones_like(sequence.mask))
    save(output, repaired, source=source, observed_mask=_provenance(sequence), **extra)
    console.print(f"wrote {output}: {int((~sequence.mask).sum())} missing joints filled with {method.value}")


def _repair_stream(stage, stream_format: str, fps, samples, options, seed) -> None:
    from posefix.stream import Stream

    if stream_format not in ("json", "npy"):
        raise PosefixInputError(f"--stream-format must be json or npy, got {stream_format!r}")
    live = Stream(stage, fps=fps, samples=samples if samples is not None else 1, seed=0 if seed is None else seed,
                  **{k: v for k, v in options.items() if k in stage.options and v is not None})
    source, sink = sys.stdin.buffer, sys.stdout.buffer
    for index, (frame, confidence) in enumerate(_stream_frames(source, stream_format)):
        out = live.push(frame, confidence)
        if stream_format == "npy":
            np.lib.format.write_array(sink, out.position.astype(np.float32))
        else:
            record = {"frame": index, "positions": np.round(out.position.astype(np.float64), 2).tolist(),
                      "uncertainty": None if out.uncertainty is None else np.round(out.uncertainty.astype(np.float64), 2).tolist()}
            sink.write((json.dumps(record) + "\n").encode())
        sink.flush()


def _stream_frames(source, stream_format: str):
    if stream_format == "npy":
        number = 0
        while source.peek(1)[:1]:
            number += 1
            try:
                # Read header and data by length: a pipe has no file position for numpy's own reader.
                version = np.lib.format.read_magic(source)
                read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                shape, fortran, dtype = read_header(source)
                if dtype.hasobject:
                    raise ValueError("object arrays are not frames")
                data = source.read(int(np.prod(shape)) * dtype.itemsize)
                frame = np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")
            except ValueError as exc:
                raise PosefixInputError(f"standard input array {number}: not a .npy frame ({exc})") from None
            yield frame.astype(np.float32), None
        return
    for number, line in enumerate(source, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise PosefixInputError(f"standard input line {number}: not JSON ({exc})") from None
        positions, confidence = (record.get("positions"), record.get("confidence")) if isinstance(record, dict) else (record, None)
        try:
            frame = np.array([[np.nan] * 3 if joint is None else joint for joint in positions], dtype=np.float32)
        except (TypeError, ValueError):
            raise PosefixInputError(f"standard input line {number}: a frame is a list of [x, y, z] or null per joint") from None
        yield frame, None if confidence is None else np.asarray(confidence, np.float32)


def _repair_many(sources, output, stage, options, fps, skeleton, seed, batch_files, drop_outliers) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from posefix.batch import find_inputs, repair_files, shard

    if output is None:
        raise PosefixInputError("several inputs need -o OUTDIR, the folder the repaired files go to")
    if output.exists() and not output.is_dir():
        raise PosefixInputError(f"{output} is a file; with several inputs -o names a folder")
    inputs = find_inputs(sources)
    rank, world = shard()
    mine = len(inputs[rank::world])
    columns = (TextColumn("repairing"), BarColumn(), MofNCompleteColumn(), TextColumn("files"), TimeRemainingColumn())
    with Progress(*columns, console=err_console, transient=True) as progress:
        bar = progress.add_task("files", total=mine)
        report = repair_files(inputs, output, stage, options={k: v for k, v in options.items() if k in stage.options},
                              fps=fps, skeleton=skeleton, seed=seed, batch_files=batch_files,
                              on_file=lambda path, state: progress.advance(bar), drop_outliers=drop_outliers)
    who = f" (process {rank + 1} of {world})" if world > 1 else ""
    console.print(f"repaired {len(report.done)} file(s) into {output}{who}, skipped {len(report.skipped)} already there, "
                  f"{len(report.failed)} failed; {report.seconds:.1f} s, "
                  f"{report.windows / max(report.seconds, 1e-9):.1f} windows/s", highlight=False)
    for path, why in report.failed.items():
        err_console.print(f"[red]failed:[/red] {path}: {why}", highlight=False)
    if report.failed:
        raise typer.Exit(2)


@app.command()
def predict(
    source: Path = typer.Argument(..., help="Observed sequence .npz (the last frames are used)."),
    predictor: str = typer.Option("zero-velocity", help="tcd, mlp, zero-velocity, constant-velocity, or MODULE:FACTORY returning a Predictor."),
    horizon: int = typer.Option(25, help="Future frames to forecast."),
    repair_first: bool = typer.Option(False, "--repair", help="Repair missing joints with the shipped Repairer first."),
    refine: bool = typer.Option(False, "--refine", help="Refine the forecast with the shipped Refiner."),
    model: str = typer.Option("cmu25", "--model", help="Repairer to use with --repair."),
    refiner: str = typer.Option("cmu25", "--refiner", help="Refiner to use with --refine (name or folder)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Output .npz (default: SOURCE.forecast.npz)."),
    fps: Optional[float] = typer.Option(None, help=FPS_HELP),
    skeleton: Optional[str] = typer.Option(None, help=SKELETON_HELP),
):
    """Forecast future frames with any predictor, optionally repairing the observation first and
    refining the forecast after.

    Writes 'positions' (the observation the predictor saw), 'observed_mask' (which joints were
    truly observed, kept from a repaired file), 'forecast' (horizon, J, 3) in mm and, with
    --refine, 'refined'.
    """
    from posefix.adapters import load_predictor
    from posefix.io import save
    from posefix.models import Refiner
    from posefix.pipeline import Pipeline

    sequence = _load(source, fps, skeleton)
    forecaster = load_predictor(predictor, skeleton=sequence.skeleton, fps=sequence.fps)
    pre = _repair_stage(RepairMethod.repairer, model) if repair_first else None
    post = Refiner.from_pretrained(refiner) if refine else None
    result = Pipeline(pre=pre, predictor=forecaster, post=post)(sequence, horizon=horizon)
    output = output or _default_output(source, "forecast")
    extra = {} if result.refined is None else {"refined": result.refined}
    save(output, sequence.with_positions(result.repaired, np.ones_like(sequence.mask)), source=source,
         observed_mask=_provenance(sequence), forecast=result.forecast, **extra)
    timings = ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in result.timings.items())
    console.print(f"wrote {output}: {horizon} frames from {predictor}{' refined' if refine else ''} ({timings})")


@app.command()
def plot(
    source: Path = typer.Argument(..., help="A posefix .npz (repaired files mark repaired joints; forecast files add the forecast)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help=".png (strip of frames) or .gif (animation)."),
    panels: int = typer.Option(8, min=1, help="Frames in a .png strip (1 or more)."),
    fps: Optional[float] = typer.Option(None, help=FPS_HELP),
    skeleton: Optional[str] = typer.Option(None, help=SKELETON_HELP),
):
    """Draw a sequence: observed joints blue, repaired red, forecast orange, refined green."""
    from posefix.plot import plot_sequence

    sequence = _load(source, fps, skeleton)
    if not sequence.mask.any():
        raise PosefixInputError(f"{source}: every joint is missing in every frame; there is nothing to draw")
    mask = _provenance(sequence)
    output = output or source.with_suffix(".png")
    if output.resolve() == source.resolve():
        raise PosefixInputError("the output path is the input file; choose another output")
    plot_sequence(sequence.positions, output, skeleton=sequence.skeleton, mask=mask, fps=sequence.fps,
                  forecast=sequence.extras.get("forecast"), refined=sequence.extras.get("refined"), panels=panels,
                  title=source.name)
    console.print(f"wrote {output}")


class Task(str, Enum):
    repair = "repair"
    stream = "stream"
    forecast = "forecast"
    pipeline = "pipeline"
    speed = "speed"
    long = "long"
    gaps = "gaps"


@app.command()
def bench(
    protocol: str = typer.Option("cmu25@25fps", help="Benchmark protocol: cmu25@25fps (CMU test split, true mm and time), "
                                 "h36m22@25fps (Human3.6M Setting-B: S5, 256 windows an action, 50 + 25 frames, MPJPE over "
                                 "32 joints, published rows beside), h36m17@25fps (Setting-C: 25 + 25 frames, 17 joints) "
                                 "or cmu-literature (CMU test files at 60 Hz, 10 + 25 frames called 40 ms apart, code "
                                 "units, 38 joints: only to compare with published tables)."),
    task: Task = typer.Option(Task.repair, help="repair: r-ADE per corruption; stream: per-frame latency and causal error "
                              "of live repair (posefix.Stream); forecast: MPJPE per horizon of every "
                              "predictor and TCD, raw / repaired / repaired and refined; pipeline: the same for one "
                              "--predictor; speed: repair timings versus steps; long: time and peak memory of one "
                              "repair against the sequence's length (--length); gaps: r-ADE on gaps longer than a Repairer's "
                              "window (--gap) in 12 s pieces of the test recordings."),
    predictor: str = typer.Option("mlp", help="With --task pipeline: zero-velocity, constant-velocity, mlp, tcd or MODULE:FACTORY."),
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with test/ (default ../shared/data/cmu_mocap)."),
    model: Optional[str] = typer.Option(None, help="Repairer to evaluate beside the baselines (default: the shipped one "
                                        "for the protocol's skeleton, if any; with --task stream its stream model, "
                                        "played beside the offline one; 'none' for baselines only)."),
    compare: Optional[list[str]] = typer.Option(None, help="With --task repair or stream: another Repairer (name or "
                                                "folder) scored in the same run, its rows named 'repairer NAME' (stream: "
                                                "'NAME: stream ...'); repeat the option."),
    ablate: bool = typer.Option(False, "--ablate", help="With --task repair or pipeline: also score the Repairer with each "
                                "of its inference steps switched off in turn (one row a step: what the step buys; "
                                "pipeline: the forecast from each such repair). With forecast or pipeline: also the "
                                "Refiner without each of its fitted steps (horizon-blend, tcd-gate), and a predictor without its own "
                                "(the MLP's mirror-average, where its config turns it on). With gaps: the Repairer without each "
                                "step that acts only on gaps longer than its window."),
    refiner: Optional[str] = typer.Option(None, help="With forecast/pipeline: the Refiner behind each predictor (default: "
                                          "the shipped one for the skeleton, if any; 'none' to skip)."),
    tcd: Optional[str] = typer.Option(None, help="With --task forecast: the TCD forecaster to evaluate (default: the "
                                      "shipped one for the skeleton, if any; 'none' to skip)."),
    samples: int = typer.Option(5, help="Repairer samples: deployable = their mean; the oracle row picks the best."),
    steps: Optional[int] = typer.Option(None, help="Repairer sampler steps (default: the model's)."),
    json_path: Optional[Path] = typer.Option(None, "--json", help="Also write every record as JSON here."),
    quick: bool = typer.Option(False, "--quick", help="A subset of the windows for a quicker check (every 5th CMU "
                               "window, every 4th Human3.6M one; about 40 of those with --task stream), not the "
                               "protocol's figures."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of the corruptions."),
    length: list[int] = typer.Option([1000, 10000, 100000], min=2, help="With --task long: frames of the repaired sequence; "
                                     "repeat the option (1000000 took 24 minutes on 2 busy cores)."),
    gap: list[int] = typer.Option([30, 60, 100, 150], min=1, help="With --task gaps: gap lengths in frames at the "
                                  "protocol's rate; each is scored with every joint missing and with the right leg "
                                  "missing (repeat the option)."),
    cameras: bool = typer.Option(False, "--cameras", help="With --task repair: also score every window seen from a random "
                                 "camera (one seeded random rotation a window), as 3D pose estimators report poses; rows "
                                 "named '(camera frame)'. With --task stream: play the windows seen from those cameras "
                                 "instead."),
    rate: Optional[list[float]] = typer.Option(None, help="With --task repair: score the windows read at this frame "
                                               "rate (the same seconds of motion, more or fewer frames); repeat the "
                                               "option. Default: 25, 60 and 120 for cmu25@25fps; the protocol's own 25 "
                                               "for the Human3.6M ones (50 is their recordings' rate)."),
    corruption: Optional[list[str]] = typer.Option(None, help="With repair/forecast/pipeline: only this corruption "
                                                   "(repeat the option; default: every benchmark pattern, see `posefix corrupt "
                                                   "--help`; leg-arm-mirrored and "
                                                   "structured-leg-mirrored hide the other side of the body). With "
                                                   "forecast/pipeline, 'none' scores the clean input alone."),
):
    """Run the fixed benchmark and print its tables (baselines beside every method).

    The protocols, corruptions and metrics are defined in docs/protocols.md of the posefix repository.
    """
    from rich.progress import Progress

    from posefix.baselines import LinearInterpolation, PCACompletion
    from posefix.bench import report
    from posefix.bench.protocols import protocol_windows
    from posefix.bench.records import write_json
    from posefix.corrupt import NOISY_PATTERNS, PATTERNS, check_patterns

    clean_only = task in (Task.forecast, Task.pipeline) and corruption == ["none"]  # the clean rows are always scored
    patterns = [] if clean_only else check_patterns(corruption) if corruption else list(PATTERNS)
    if task == Task.long:
        from posefix.bench.long import run_long_bench

        model = model or "cmu25"
        if model == "none":
            raise PosefixInputError("--task long times a Repairer beside linear interpolation; pass --model")
        with Progress(console=err_console, transient=True) as progress:
            bar = progress.add_task("long sequences", total=2 * len(length))
            records = run_long_bench(length, model=model, data=data, on_progress=lambda: progress.advance(bar))
        console.print(report.long_table(records))
        if json_path:
            write_json(records, json_path)
            console.print(f"wrote {len(records)} records to {json_path}")
        return
    if task == Task.gaps:
        _gap_bench(protocol, data, model, gap, ablate=ablate, quick=quick, seed=seed, samples=samples, json_path=json_path)
        return
    windows = protocol_windows(protocol, data, task="repair" if task in (Task.repair, Task.speed, Task.stream) else "forecast",
                               quick=quick)
    from posefix.hub import stream_model

    chosen = model
    model, refiner, tcd = (_shipped_or(choice, kind, windows.skeleton, windows.fps)
                           for choice, kind in ((model, "repairer"), (refiner, "refiner"), (tcd, "tcd")))
    played = stream_model(model) if task == Task.stream and chosen is None and model != "none" else model
    repairer = None if model == "none" else _repair_stage(RepairMethod.repairer, played)
    actions = f", {len(set(windows.groups))} actions: {', '.join(dict.fromkeys(windows.groups))}" if windows.groups is not None else ""
    console.print(f"{protocol}: {len(windows.windows)} test windows{' (quick subset)' if quick else ''}{actions}")
    with Progress(console=err_console, transient=True) as progress:
        if task == Task.stream:
            from posefix.bench.stream import QUICK_WINDOWS, STREAM_PATTERNS, run_stream_bench

            if repairer is None:
                raise PosefixInputError("--task stream plays a Repairer frame by frame; pass --model")
            patterns_played = patterns if corruption else list(STREAM_PATTERNS)
            if cameras:
                from dataclasses import replace

                from posefix.bench.protocols import seen_from_cameras

                windows = replace(seen_from_cameras(windows, seed), protocol=f"{windows.protocol}, seen from random cameras")
            bar = progress.add_task("stream", total=len(patterns_played))
            # One sample a frame, the Stream's default: the latency a live loop gets.
            every = max(1, len(windows.windows) // QUICK_WINDOWS) if quick else 10
            others = {name: _repair_stage(RepairMethod.repairer, name) for name in compare or ()}
            reference = repairer
            if played != model:  # the skeleton's stream model: its offline model beside it sets the offline repair
                reference = _repair_stage(RepairMethod.repairer, model)
                others = {f"{model} (offline model)": reference, **others}
            records = run_stream_bench(windows, repairer, patterns=patterns_played, every=every, seed=seed, samples=1,
                                       compare=others, reference=reference, on_progress=lambda: progress.advance(bar))
            tables = [report.pivot_table([r for r in records if r.method == method], "live repair, frame by frame: "
                                         f"{method if ': ' in method else f'{played}: {method}'} (posefix.Stream, batch "
                                         f"1, 2 threads){', seen from random cameras' if cameras else ''}",
                                         rows="corruption", columns="metric")
                      for method in dict.fromkeys(r.method for r in records)]
        elif task == Task.repair:
            from posefix.bench.repair import run_repair_bench
            from posefix.models.repairer import BODY_FRAME_STEP, STEADY_UP_STEP

            from posefix.validate import check_fps

            from posefix.smoothing import OneEuro, SavitzkyGolay

            methods = {"linear-interp": LinearInterpolation(), "pca": PCACompletion()}
            smoothers = {"savitzky-golay (7, 2)": SavitzkyGolay(), "one-euro": OneEuro()}
            if any(p in NOISY_PATTERNS for p in patterns):
                methods.update(smoothers)
            if repairer is not None:
                methods["repairer"] = repairer
            for other in compare or ():
                methods[f"repairer {other}"] = _repair_stage(RepairMethod.repairer, other)
            if ablate:
                methods.update(_ablated(repairer))
            # Other rates re-read the same windows from the recordings.
            default_rates = [25.0, 60.0, 120.0] if protocol == "cmu25@25fps" else [windows.fps]
            rates = list(dict.fromkeys(check_fps(r, "--rate") for r in (rate or default_rates)))
            # Seen from cameras: the ablation's rows other than the pelvis frame's steps would repeat the protocol's own.
            frame_steps = [f" without {step}" for step in (BODY_FRAME_STEP, STEADY_UP_STEP)]
            turned = {name: stage for name, stage in methods.items()
                      if cameras and (" without " not in name or any(name.endswith(step) for step in frame_steps))}
            bar = progress.add_task("repair", total=len(patterns) * (len(methods) * len(rates) + len(turned)))
            records = []
            if turned:
                from posefix.bench.protocols import seen_from_cameras

                records += run_repair_bench(seen_from_cameras(windows, seed), turned, patterns=patterns, samples=samples,
                                            steps=steps, seed=seed, on_progress=lambda: progress.advance(bar),
                                            suffix=" (camera frame)", denoise_only=smoothers)
            for fps in rates:
                at_rate = windows if fps == windows.fps else protocol_windows(protocol, data, task="repair", quick=quick, fps=fps)
                records += run_repair_bench(at_rate, methods, patterns=patterns, samples=samples, steps=steps, seed=seed,
                                            on_progress=lambda: progress.advance(bar),
                                            suffix="" if fps == windows.fps else f" @ {fps:g} fps", denoise_only=smoothers)
            from posefix.bench.published import published_denoise_rows, published_repair_rows
            from posefix.bench.records import Record

            for label, kind, values in published_repair_rows(protocol):
                records += [Record(label, pattern, "r-ADE", value, n_windows=0, seconds=0.0, task="repair",
                                   protocol=protocol, kind=kind) for pattern, value in values.items() if pattern in patterns]
            if "estimator" in patterns:
                for label, values in published_denoise_rows(protocol):
                    records += [Record(label, "estimator", metric, value, n_windows=0, seconds=0.0, task="repair",
                                       protocol=protocol, kind="published") for metric, value in values.items()]
            tables = report.repair_tables(records)
        elif task in (Task.forecast, Task.pipeline):
            from posefix.adapters import ConstantVelocity, ZeroVelocity, load_predictor
            from posefix.baselines import ZeroFill
            from posefix.bench.forecast import run_forecast_bench
            from posefix.models import TCD, Refiner

            post = None if refiner == "none" else Refiner.from_pretrained(refiner)
            forecaster = None
            if task == Task.forecast:
                predictors = {"zero-velocity": ZeroVelocity(windows.skeleton, windows.fps),
                              "constant-velocity": ConstantVelocity(windows.skeleton, windows.fps)}
                if _shipped_or(None, "forecaster", windows.skeleton, windows.fps) != "none":
                    predictors["mlp"] = load_predictor("mlp", skeleton=windows.skeleton, fps=windows.fps)
                repairs = {ZeroFill.name: ZeroFill(), "linear-interp": LinearInterpolation(), "pca": PCACompletion()}
                forecaster = None if tcd == "none" else TCD.from_pretrained(tcd)
            else:
                predictors = {predictor: load_predictor(predictor, skeleton=windows.skeleton, fps=windows.fps)}
                repairs = {ZeroFill.name: ZeroFill(), "linear-interp": LinearInterpolation()}
            if repairer is not None:
                repairs["repairer"] = repairer
            if ablate and task == Task.pipeline:
                repairs.update(_ablated(repairer))
            bar = progress.add_task("forecast", total=len(patterns) + 1)
            records = run_forecast_bench(windows, predictors, repairs, refiner=post, tcd=forecaster, patterns=patterns, seed=seed,
                                         ablate=ablate, on_progress=lambda: progress.advance(bar))
            tables = report.forecast_tables(records)
            if task == Task.forecast:
                from posefix.bench.speed import run_forecast_speed_bench

                speed = run_forecast_speed_bench(windows.windows, tcd=forecaster, refiner=post, predictors=predictors,
                                                 repairer=repairer, repeats=3 if quick else 10)
                records += speed
                tables.append(report.pivot_table(speed, "speed at batch 1 (2 threads)", rows="method", columns="metric"))
        else:
            from posefix.bench.speed import run_speed_bench

            if repairer is None:
                raise PosefixInputError("--task speed times a Repairer; pass --model")
            progress.add_task("timing", total=None)
            records = run_speed_bench(repairer, windows.windows, repeats=3 if quick else 5, with_reference=not quick)
            tables = report.speed_tables(records)
    for table in tables:
        console.print(table)
    if json_path:
        write_json(records, json_path)
        console.print(f"wrote {len(records)} records to {json_path}")


def _ablated(repairer) -> dict:
    """The Repairer with each of its active inference steps switched off in turn, by row name."""
    if repairer is None:
        raise PosefixInputError("--ablate switches off the inference steps of a Repairer; pass --model")
    return {f"repairer without {step}": repairer.without(step) for step in repairer.active_steps()}


def _gap_bench(protocol, data, model, gaps, *, ablate, quick, seed, samples, json_path) -> None:
    """`posefix bench --task gaps`: linear interpolation and the Repairer on long gaps (posefix.bench.gaps)."""
    from rich.progress import Progress

    from posefix.baselines import LinearInterpolation
    from posefix.bench import report
    from posefix.bench.gaps import GAP_KINDS, GAP_STEPS, PIECE_SECONDS, PROTOCOL_SKELETONS, gap_pieces, run_gap_bench
    from posefix.bench.records import write_json

    pieces = gap_pieces(protocol, data, count=20 if quick else 60)
    model = _shipped_or(model, "repairer", PROTOCOL_SKELETONS[protocol], 25.0)
    methods = {"linear-interp": LinearInterpolation()}
    if model != "none":
        repairer = methods["repairer"] = _repair_stage(RepairMethod.repairer, model)
        if ablate:
            methods.update({f"repairer without {step}": repairer.without(step) for step in GAP_STEPS
                            if step in repairer.active_steps()})
    elif ablate:
        raise PosefixInputError("--ablate switches off the inference steps of a Repairer; pass --model")
    console.print(f"{protocol}: {len(pieces)} pieces of {PIECE_SECONDS:g} s from the test recordings")
    with Progress(console=err_console, transient=True) as progress:
        bar = progress.add_task("gaps", total=len(methods) * len(GAP_KINDS) * len(gaps))
        records = run_gap_bench(pieces, methods, skeleton=PROTOCOL_SKELETONS[protocol], protocol=protocol, gaps=gaps,
                                seed=seed, samples=samples, on_progress=lambda record: progress.advance(bar))
    console.print(report.gap_table(records))
    if json_path:
        write_json(records, json_path)
        console.print(f"wrote {len(records)} records to {json_path}")


def _shipped_or(choice: str | None, kind: str, skeleton: str, fps: float) -> str:
    """The model the user chose, else the shipped ``kind`` for ``skeleton`` at ``fps``, else 'none' (said on the terminal)."""
    if choice is not None:
        return choice
    from posefix.hub import available

    if any(entry["kind"] == kind and entry["skeleton"] == skeleton and entry["fps"] == fps for entry in available()):
        return skeleton
    err_console.print(f"no shipped {kind} for {skeleton} at {fps:g} fps: its rows are left out", highlight=False)
    return "none"


@train_app.callback(invoke_without_command=True)
def train_callback(
    ctx: typer.Context,
    recipe: Optional[str] = typer.Option(None, help="Run every stage that makes a shipped model, from random weights: a "
                                         "recipe of the package (`posefix train --list` names them) or a recipe JSON "
                                         "file."),
    out: Optional[Path] = typer.Option(None, help="Run folder of the recipe: one folder a stage, final/ with the model "
                                       "and its provenance.json."),
    resume: bool = typer.Option(False, "--resume", help="Continue a recipe run in OUT: finished stages are kept, the one "
                                "in flight continues from its checkpoint."),
    set_: Optional[list[str]] = typer.Option(None, "--set", help="Override a stage setting, STAGE.FIELD=VALUE or "
                                             "*.FIELD=VALUE (every stage with that field); recorded in the provenance, "
                                             "so the result no longer claims to be the recipe's. Repeat the option."),
    data: Optional[Path] = typer.Option(None, help="The recipe's data set: a CMU-Mocap folder with train/ (default "
                                        "../shared/data/cmu_mocap) or, for the h36m recipes, a Human3.6M exp-map folder "
                                        "with S1/ ... S11/ (default $POSEFIX_H36M or ./data/h36m)."),
    threads: Optional[int] = typer.Option(None, min=1, help="Torch threads for every stage."),
    device: Optional[str] = typer.Option(None, help="cpu or cuda, for the stages that train."),
    list_: bool = typer.Option(False, "--list", help="List the package's recipes and exit."),
):
    """Train the models posefix ships: `--recipe NAME --out DIR` runs a whole recipe; the subcommands run one step."""
    from posefix.train.recipe import available_recipes, load_recipe, run_recipe

    if list_:
        for name in available_recipes():
            recipe, _ = load_recipe(name)
            console.print(f"[bold]{name}[/bold] ({len(recipe.stages)} stage(s): "
                          f"{', '.join(s.name for s in recipe.stages)}): {recipe.description}", highlight=False)
        raise typer.Exit()
    if ctx.invoked_subcommand is not None:
        if recipe is not None:
            raise PosefixInputError("--recipe runs a whole recipe; leave out the subcommand "
                                    f"{ctx.invoked_subcommand!r}, or drop --recipe to run that step alone")
        return
    if recipe is None:
        console.print(ctx.get_help())
        raise typer.Exit()
    if out is None:
        raise PosefixInputError(f"--recipe {recipe} needs --out DIR, the folder its stages write into (e.g. runs/{recipe})")
    final = run_recipe(recipe, out, resume=resume, overrides=set_ or (), data=str(data) if data else None,
                       threads=threads, device=device, log=lambda line: console.print(line, highlight=False))
    console.print(f"wrote {final}")


@train_app.command("repairer")
def train_repairer_command(
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    out: Path = typer.Option(Path("runs/repairer"), help="Run folder: checkpoint, log, and final/ with the model."),
    iterations: int = typer.Option(12000, help="Optimiser steps."),
    batch_size: int = typer.Option(32, help="Windows per step (per process under torchrun)."),
    lr: float = typer.Option(1e-3, help="Peak learning rate (warm-up, then cosine decay)."),
    width: int = typer.Option(256, help="Network width."),
    depth: Optional[int] = typer.Option(None, help="Residual layers (each temporal then spatial); default 8, or with "
                                        "--init that Repairer's; more than --init's adds layers that start as identity maps."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of weights, batches and corruptions."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/checkpoint.safetensors."),
    threads: Optional[int] = typer.Option(None, help="Torch threads (default: torch's choice)."),
    precision: str = typer.Option("float32", help="Arithmetic of the training forward pass: float32, or bfloat16 "
                                  "(autocast; about half the time a step on CPUs with AMX/AVX512-BF16 and on GPUs; elsewhere "
                                  "the run falls back to float32 and records it)."),
    network: str = typer.Option("mixer", help="Denoiser design: mixer (joint tokens) or frames (frame tokens, attention)."),
    stride: int = typer.Option(2, help="Frames between training windows."),
    phase: list[float] = typer.Option([0.0, 0.2, 0.4, 0.6, 0.8], help="Resampling phase offsets (augmentation); repeat the option."),
    speed: list[float] = typer.Option([1.0], help="Playback speeds of the training motion (augmentation: 1.25 plays it "
                                      "a quarter faster); repeat the option."),
    hold_out: Optional[list[str]] = typer.Option(None, help="Leave this train-split file out of training (e.g. "
                                                 "walking/walking_5), to validate on it later; repeat the option."),
    checkpoint_every: int = typer.Option(500, help="Steps between checkpoints."),
    window: int = typer.Option(50, help="Frames per training window."),
    future_frames: int = typer.Option(0, help="Trailing frames always hidden: a block that forecasts them (TCD's short-term block uses 5)."),
    future_decay: Optional[float] = typer.Option(None, help="First guess of those frames: damped velocity with this decay per frame (default: hold the last)."),
    edge_decay: Optional[float] = typer.Option(None, help="First guess of the gaps at a window's ends: continue the motion, "
                                               "damped by this factor per frame (1: constant velocity; default: hold the edge observation)."),
    init: Optional[str] = typer.Option(None, help="Start from this Repairer (name or folder); its network settings are kept "
                                       "(a larger --depth grows it)."),
    balance_actions: bool = typer.Option(False, "--balance-actions", help="Draw windows so that every action of the train split is equally likely."),
    warmup: int = typer.Option(300, help="Warm-up steps of the learning rate."),
    end_weight: float = typer.Option(0.0, help="Extra loss weight on the last frame, halving per frame before it "
                                     "(the frames a forecaster reads most; 0 weighs every frame alike)."),
    velocity_weight: float = typer.Option(0.0, help="Loss weight on the error of the last frame's velocity where a joint "
                                          "is missing in either of the last two frames (a forecaster carries it forward)."),
    rigid_guess: bool = typer.Option(False, "--rigid-guess", help="Move the first guess of the missing joints onto the "
                                     "skeleton's rigid lengths (a long gap at a window's end then starts near the body)."),
    min_step: int = typer.Option(0, help="Train only on diffusion steps from this one to the noisiest (49): a few-step "
                                 "sampler decides its estimate there, and cmu25's calls step 49 only (0 trains on every step)."),
    ema: float = typer.Option(0.999, help="Decay of the weights' moving average (lower it for a short fine-tune)."),
    pattern: Optional[list[str]] = typer.Option(None, help="Corruption drawn per window; repeat the option, and a name, "
                                                "to draw it more often (random-joints: a rate from 0.05-0.7). "
                                                "Default: every benchmark pattern, random-joints twice."),
):
    """Train a Repairer on the train split only (P1 windows, every corruption pattern, mirroring).

    Run data-parallel with `torchrun --nproc-per-node N -m posefix.cli train repairer ...`.
    """
    from posefix.train.repairer import TrainConfig, train_repairer

    config = TrainConfig(data=str(data) if data else None, out=str(out), iterations=iterations, batch_size=batch_size,
                         lr=lr, width=width, depth=depth, seed=seed, device=device, threads=threads, network=network,
                         precision=precision, stride=stride, phases=phase, speeds=speed, held_out=hold_out or [], checkpoint_every=checkpoint_every,
                         window=window, future_frames=future_frames, future_decay=future_decay, edge_decay=edge_decay, init=init,
                         balance_actions=balance_actions, warmup=warmup, end_weight=end_weight, velocity_weight=velocity_weight,
                         rigid_guess=rigid_guess, min_step=min_step, ema=ema, **({"patterns": tuple(pattern)} if pattern else {}))
    final = train_repairer(config, resume=resume)
    console.print(f"wrote {final}")


@train_app.command("sampler")
def train_sampler_command(
    model: str = typer.Argument(..., help="The Repairer (name or folder); it is copied, never edited in place."),
    out: Path = typer.Option(..., help="Folder for the Repairer with its chosen default sampler."),
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    windows: int = typer.Option(150, min=1, help="Train-split windows scored."),
    threads: Optional[int] = typer.Option(None, min=1, help="Torch threads."),
):
    """Choose a Repairer's default DDIM steps x samples by r-ADE on train-split windows (the files it held out of
    training when it has any; never the test split), and record the scores in its config."""
    from posefix.train.sampler import ChooseSamplerConfig, choose_sampler

    final = choose_sampler(ChooseSamplerConfig(model=model, out=str(out), data=str(data) if data else None,
                                               windows=windows, threads=threads))
    console.print(f"wrote {final}")


@train_app.command("end-correction")
def train_end_correction_command(
    repairer: str = typer.Option("cmu25", help="The Repairer to correct (name or folder); an end correction it already "
                                 "has is replaced."),
    out: Path = typer.Option(Path("runs/repairer-ends"), help="Folder for the Repairer with its correction."),
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    context: int = typer.Option(5, help="Last frames of each window the correction reads."),
    frames: int = typer.Option(2, help="Last frames of each window whose missing joints it corrects."),
    ridge: float = typer.Option(10.0, help="Ridge strength (features in units of 50 mm)."),
    max_gap: int = typer.Option(9, help="Correct only joints hidden for at most this many frames at the end."),
    pattern: Optional[list[str]] = typer.Option(None, help="Corruption drawn per window (repeat the option, and a name to "
                                                "draw it more often; random-joints: a rate from 0.05-0.7). Default: "
                                                "the Repairer's training mix without its noisy patterns."),
    hold_out: Optional[list[str]] = typer.Option(None, help="Leave this train-split file out (repeat the option); "
                                                 "default: the files the Repairer held out of its own training."),
    speed: list[float] = typer.Option([0.8, 1.0, 1.25], help="Playback speeds of the windows; repeat the option."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of the corruptions, mirroring and samples."),
    threads: Optional[int] = typer.Option(None, help="Torch threads."),
):
    """Fit a linear correction of the missing joints at the end of each repaired window (closed form).

    The Repairer repairs corrupted train-split windows (patterns with exact observations, drawn as in its
    training); a ridge regression on each window's last CONTEXT frames predicts its error at the missing
    joints of the last FRAMES frames, where a forecaster reads. About 10 minutes on 2 cores.
    """
    from posefix.models.end_correction import EndCorrectionConfig
    from posefix.train.end_correction import FitEndCorrectionConfig, fit_repairer_end_correction

    config = FitEndCorrectionConfig(repairer=repairer, out=str(out), data=str(data) if data else None,
                                    correction=EndCorrectionConfig(context=context, frames=frames, ridge=ridge,
                                                                   max_gap=max_gap),
                                    patterns=pattern, held_out=hold_out, speeds=speed, seed=seed, threads=threads)
    final = fit_repairer_end_correction(config)
    console.print(f"wrote {final}")


@train_app.command("gap-blend")
def train_gap_blend_command(
    repairer: str = typer.Option("cmu25", help="The Repairer to blend (name or folder); a blend it already has is "
                                 "replaced."),
    out: Path = typer.Option(Path("runs/repairer-blend"), help="Folder for the Repairer with its blend."),
    data: Optional[Path] = typer.Option(None, help="The data set's folder (default: posefix.io.dataset.find_root)."),
    hold_out: Optional[list[str]] = typer.Option(None, help="Train-split file to fit on where the data set has no "
                                                 "validation split (repeat the option); default: the files the "
                                                 "Repairer held out of its own training."),
    train_split: bool = typer.Option(False, "--train-split", help="Fit on the whole train split: for a Repairer "
                                     "that held nothing out (the record says its network fitted those files)."),
    stride: int = typer.Option(2, min=1, help="Frames between the validation windows."),
    draws: int = typer.Option(4, min=1, help="Masks drawn per window."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of the masks and samples."),
    threads: Optional[int] = typer.Option(None, help="Torch threads."),
):
    """Fit the share of the network's repair kept over linear interpolation, by joint and gap (closed form).

    The Repairer repairs validation windows (Human3.6M: S11; CMU: train files held out) under the exact
    benchmark patterns and blocks that hide whole limbs for any length; for each joint, gap position (inside,
    at an end), fraction of the body seen and span, the share with the lowest mean error is kept. About a
    minute on 2 cores.
    """
    from posefix.train.gap_blend import FitGapBlendConfig, fit_gap_blend

    config = FitGapBlendConfig(model=repairer, out=str(out), data=str(data) if data else None, held_out=hold_out,
                               train_split=train_split, stride=stride, draws=draws, seed=seed, threads=threads)
    final = fit_gap_blend(config)
    console.print(f"wrote {final}")


@train_app.command("refiner")
def train_refiner_command(
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    out: Path = typer.Option(Path("runs/refiner"), help="Run folder: checkpoint, log, and final/ with the model."),
    predictor: Optional[str] = typer.Option(None, help="Fine-tune for this frozen predictor alone (name or MODULE:FACTORY); "
                                            "without it, train the generic Refiner on the whole forecast family."),
    init: Optional[str] = typer.Option(None, help="Weights to start from: a Refiner or Repairer (default: cmu25-refiner "
                                       "with --predictor, else cmu25-repairer)."),
    iterations: Optional[int] = typer.Option(None, help="Optimiser steps (default 4000, or 1500 when fine-tuning)."),
    batch_size: int = typer.Option(32, help="Windows per step (per process under torchrun)."),
    lr: Optional[float] = typer.Option(None, help="Peak learning rate (default 5e-4, or 2e-4 when fine-tuning)."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of batches, corruptions and forecast draws."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    threads: Optional[int] = typer.Option(None, help="Torch threads."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/checkpoint.safetensors."),
):
    """Train the Refiner: it learns to correct forecasts given the observation.

    The generic Refiner sees forecasts from a family (zero / constant / damped
    velocity, perturbed and time-warped ground truth, the shipped MLP); with
    --predictor it is fine-tuned on one frozen predictor's forecasts.
    """
    from posefix.train.refiner import TrainRefinerConfig, train_refiner

    tuning = predictor is not None
    config = TrainRefinerConfig(data=str(data) if data else None, out=str(out), predictor=predictor,
                                init=init or ("cmu25-refiner" if tuning else "cmu25-repairer"),
                                iterations=iterations if iterations is not None else (1500 if tuning else 4000), batch_size=batch_size,
                                lr=lr if lr is not None else (2e-4 if tuning else 5e-4), warmup=100 if tuning else 300, seed=seed,
                                device=device, threads=threads)
    final = train_refiner(config, resume=resume)
    console.print(f"wrote {final}")


@train_app.command("tcd")
def train_tcd_command(
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    out: Path = typer.Option(Path("runs/tcd"), help="Run folder: short/, long/ and final/ with the joined model."),
    short: Optional[Path] = typer.Option(None, help="An already trained short-term block (skips its training)."),
    long: Optional[Path] = typer.Option(None, help="An already trained long-term block (skips its training)."),
    short_iterations: int = typer.Option(3000, help="Steps of the short-term block."),
    long_iterations: int = typer.Option(3000, help="Steps of the long-term block."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    threads: Optional[int] = typer.Option(None, help="Torch threads."),
    resume: bool = typer.Option(False, "--resume", help="Continue each block from its checkpoint."),
):
    """Train TCD: the short-term block (repairs the observation, predicts 5 frames), then the long-term
    block (all 25 frames from the observation and the short-term forecast); both start from the
    shipped Repairer and see every corruption pattern."""
    from posefix.train.tcd import TrainTCDConfig, train_tcd

    config = TrainTCDConfig(data=str(data) if data else None, out=str(out), short=str(short) if short else None,
                            long=str(long) if long else None,
                            short_iterations=short_iterations, long_iterations=long_iterations, seed=seed, device=device,
                            threads=threads)
    final = train_tcd(config, resume=resume)
    console.print(f"wrote {final}")


@train_app.command("forecaster")
def train_forecaster_command(
    data: Optional[Path] = typer.Option(None, help="CMU-Mocap folder with train/ (default ../shared/data/cmu_mocap)."),
    out: Path = typer.Option(Path("runs/forecaster"), help="Run folder: log and final/ with the model."),
    iterations: int = typer.Option(6000, help="Optimiser steps."),
    batch_size: int = typer.Option(64, help="Windows per step."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of weights and batches."),
    threads: Optional[int] = typer.Option(None, help="Torch threads."),
    stride: int = typer.Option(2, help="Frames between training windows."),
    phase: list[float] = typer.Option([0.0, 0.2, 0.4, 0.6, 0.8], help="Resampling phase offsets; repeat the option."),
    hold_out: Optional[list[str]] = typer.Option(None, help="Leave this train-split file out of training (e.g. "
                                                 "walking/walking_2; repeat the option), for steps fitted after it on "
                                                 "motion it has not fitted."),
):
    """Train the small DCT + MLP forecaster on clean train-split windows (a stand-in frozen model)."""
    from posefix.train.forecaster import TrainForecasterConfig, run

    final = run(TrainForecasterConfig(data=str(data) if data else None, out=str(out), iterations=iterations,
                                      batch_size=batch_size, seed=seed, threads=threads, stride=stride, phases=phase,
                                      held_out=hold_out or []))
    console.print(f"wrote {final}")


@app.command()
def card(
    folder: Path = typer.Argument(..., help="A model folder made by a recipe (with provenance.json): a Repairer, a "
                                  "forecaster, a TCD or a Refiner."),
    repair: Optional[Path] = typer.Option(None, help="Records of `posefix bench --task repair --json FILE` for this "
                                          "model (a Repairer's card needs them)."),
    forecast: Optional[Path] = typer.Option(None, help="Records of `posefix bench --task forecast --json FILE` run with "
                                            "this model shipped (a forecaster's, TCD's or Refiner's card needs them)."),
    speed: Optional[Path] = typer.Option(None, help="Records of `posefix bench --task speed --json FILE`."),
    mirrored: Optional[Path] = typer.Option(None, help="Records of the repair benchmark on leg-arm-mirrored and "
                                            "structured-leg-mirrored."),
    limit: Optional[list[str]] = typer.Option(None, help="A known limit, in one sentence (repeat the option)."),
    ablation: Optional[Path] = typer.Option(None, help="Records of a separate `posefix bench --task repair --ablate` run "
                                            "(e.g. --quick); default: the ablation rows of --repair, if any."),
    pipeline_ablation: Optional[Path] = typer.Option(None, help="Records of `posefix bench --task pipeline --ablate` "
                                                     "(a Repairer's card: the 80 ms forecast from each ablated repair)."),
    stream: Optional[Path] = typer.Option(None, help="Records of `posefix bench --task stream --json FILE` (a "
                                          "Repairer's card: per-frame latency and newest-frame error, live)."),
):
    """Write a model's CARD.md from its config, its provenance and the benchmark's JSON records."""
    from posefix.cards import write_forecast_card, write_repairer_card
    from posefix.hub import CONFIG
    from posefix.train.recipe import PROVENANCE

    if not (folder / PROVENANCE).is_file() or not (folder / CONFIG).is_file():
        raise PosefixInputError(f"{folder}: no {PROVENANCE} or {CONFIG}; cards are written for models made by "
                                "`posefix train --recipe` (its final/ folder)")
    kind = json.loads((folder / CONFIG).read_text()).get("kind")
    needed = {"repairer": ("--repair", repair), "forecaster": ("--forecast", forecast), "tcd": ("--forecast", forecast),
              "refiner": ("--forecast", forecast)}
    if kind not in needed:
        raise PosefixInputError(f"{folder}: cards are written for Repairers, forecasters, TCDs and Refiners, this is a {kind}")
    option, given = needed[kind]
    if given is None:
        raise PosefixInputError(f"a {kind}'s card is written from benchmark records: pass {option} FILE")
    records = {}
    for name, path in (("repair", repair), ("forecast", forecast), ("speed", speed), ("mirrored", mirrored),
                       ("ablation", ablation), ("pipeline", pipeline_ablation), ("stream", stream)):
        if path is not None:
            try:
                records[name] = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise PosefixInputError(f"{path}: not the JSON `posefix bench --json` writes ({exc})") from None
    if kind != "repairer":
        try:
            written = write_forecast_card(folder, records["forecast"], tuple(limit or ()))
        except ValueError as exc:
            raise PosefixInputError(f"{forecast}: {exc}") from None
    else:
        written = write_repairer_card(folder, records["repair"], records.get("speed"), records.get("mirrored"),
                                      tuple(limit or ()), records.get("ablation"), records.get("pipeline"),
                                      records.get("stream"))
    console.print(f"wrote {written}")


@app.command()
def models():
    """List the shipped models with the headline numbers of their cards."""
    from rich.table import Table

    from posefix.hub import available

    table = Table(title="shipped models")
    for column in ("name", "kind", "skeleton", "fps", "headline"):
        table.add_column(column)
    for entry in available():
        headline = next((line.strip("> ").strip() for line in entry["card"].splitlines() if line.startswith(">")), "")
        table.add_row(entry["name"], entry["kind"], str(entry["skeleton"]), str(entry["fps"]), headline)
    console.print(table)


@app.command()
def demo(
    output: Path = typer.Option(Path("posefix-demo"), "-o", "--output", help="Folder for the demo's files."),
    pattern: str = typer.Option("leg-arm", help="Corruption applied to the bundled sample."),
    seed: int = typer.Option(0, min=0, max=SEED_MAX, help="Seed of the corruption and the samples."),
):
    """Corrupt -> repair -> forecast -> picture on a bundled CMU sample, printing the errors."""
    from posefix.demo import run_demo

    run_demo(output, pattern=pattern, seed=seed, console=console)


# Config fields whose option is repeated once per item, and so is named in the singular.
REPEATED_OPTIONS = {"phases": "phase", "patterns": "pattern", "speeds": "speed", "held_out": "hold_out"}


def option_name(location) -> str:
    field = str(location[0]) if location else ""
    return REPEATED_OPTIONS.get(field, field).replace("_", "-")


def main() -> None:
    try:
        code = app(standalone_mode=False)
    except ClickException as exc:
        # A missing or malformed option: one line, as for every other bad input.
        command = f" {exc.ctx.info_name}" if getattr(exc, "ctx", None) is not None and exc.ctx.parent is not None else ""
        if exc.format_message():  # empty when the help was shown for a bare command
            err_console.print(f"[red]error:[/red] {exc.format_message()} (see `posefix{command} --help`)", highlight=False)
        sys.exit(exc.exit_code)
    except typer.Abort:
        sys.exit(1)
    except PosefixError as exc:
        err_console.print(f"[red]error:[/red] {exc}", highlight=False)
        sys.exit(2)
    except OSError as exc:
        # Reading or writing failed outside posefix's own checks (permissions, a full disk, a vanished file).
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        err_console.print(f"[red]error:[/red] {where}{exc.strerror or exc}", highlight=False)
        sys.exit(2)
    except ValidationError as exc:
        # A setting the options accept but the config does not (a negative weight, say): name the option.
        reasons = "; ".join(f"--{option_name(e['loc'])}: {e['msg']}" for e in exc.errors())
        err_console.print(f"[red]error:[/red] {reasons}", highlight=False)
        sys.exit(2)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
