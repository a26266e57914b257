"""Recipes: everything that makes a shipped model, from random weights, in one command.

A recipe (``posefix/recipes/NAME.json``) is a list of stages, each a task of ``TASKS`` with its
config. A config value ``"@stage"`` names the model an earlier stage wrote; a model the recipe does
not make itself (a shipped parent) is named in ``parents`` with the sha256 of its weights, and the
run refuses to start from anything else. Each stage writes into ``OUT/<stage>``; the last stage's
model is copied to ``OUT/final`` with ``provenance.json`` beside its config: the recipe and its
sha256, every stage's fully resolved config, the code version, the data files read and their
sha256, wall times, the machine, and every parent by the sha256 of its weights.

``resume=True`` continues a run: finished stages whose resolved config is unchanged are kept, the
stage in flight continues from its checkpoint, and a stage folder written with other settings is
refused rather than mixed in.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import subprocess
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from posefix.errors import PosefixInputError
from posefix.hub import CONFIG, WEIGHTS, resolve, sha256_of
from posefix.io.atomic import atomic_write
from posefix.train.loop import native_bfloat16

STATE = "recipe-state.json"
PROVENANCE = "provenance.json"
# Settings that change where or how fast a stage runs, not what it computes.
MACHINE_FIELDS = ("out", "threads", "device")
# Config fields that name a model to start from or to process.
MODEL_FIELDS = ("init", "model", "repairer", "short", "long", "tcd")


@dataclass(frozen=True)
class Task:
    config: type[BaseModel]
    run: Callable[..., Path]  # (config, resume=..., progress=...) -> the model folder written
    out_is_model: bool = False  # the config's ``out`` is the model folder itself, not a run folder with final/ in it


def _tasks() -> dict[str, Task]:
    from posefix.train.calibration import CalibrateUncertaintyConfig, calibrate_uncertainty
    from posefix.train.end_correction import FitEndCorrectionConfig, fit_repairer_end_correction
    from posefix.train.forecaster import TrainForecasterConfig
    from posefix.train.gap_blend import FitGapBlendConfig, fit_gap_blend
    from posefix.train.gap_steps import ChooseGapStepsConfig, choose_gap_steps
    from posefix.train.forecaster import run as train_forecaster
    from posefix.train.horizon_blend import FitHorizonBlendConfig, fit_horizon_blend
    from posefix.train.refiner import TrainRefinerConfig, train_refiner
    from posefix.train.repairer import TrainConfig, train_repairer
    from posefix.train.sampler import ChooseSamplerConfig, choose_sampler
    from posefix.train.tcd import TrainTCDConfig, train_tcd
    from posefix.train.tcd_gate import FitTCDGateConfig, fit_tcd_gate

    return {
        "train-repairer": Task(TrainConfig, lambda c, resume, progress: train_repairer(c, resume=resume, progress=progress)),
        "choose-sampler": Task(ChooseSamplerConfig, lambda c, resume, progress: choose_sampler(c, progress=progress), True),
        "fit-end-correction": Task(FitEndCorrectionConfig,
                                   lambda c, resume, progress: fit_repairer_end_correction(c, progress=progress), True),
        "fit-gap-blend": Task(FitGapBlendConfig, lambda c, resume, progress: fit_gap_blend(c, progress=progress), True),
        "calibrate-uncertainty": Task(CalibrateUncertaintyConfig,
                                      lambda c, resume, progress: calibrate_uncertainty(c, progress=progress), True),
        "choose-gap-steps": Task(ChooseGapStepsConfig, lambda c, resume, progress: choose_gap_steps(c, progress=progress), True),
        "train-refiner": Task(TrainRefinerConfig, lambda c, resume, progress: train_refiner(c, resume=resume, progress=progress)),
        "fit-horizon-blend": Task(FitHorizonBlendConfig, lambda c, resume, progress: fit_horizon_blend(c, progress=progress),
                                  True),
        "fit-tcd-gate": Task(FitTCDGateConfig, lambda c, resume, progress: fit_tcd_gate(c, progress=progress), True),
        "train-tcd": Task(TrainTCDConfig, lambda c, resume, progress: train_tcd(c, resume=resume, progress=progress)),
        "train-forecaster": Task(TrainForecasterConfig, lambda c, resume, progress: train_forecaster(c, progress=progress)),
    }


class Stage(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=r"^[a-z0-9][a-z0-9-]*$")
    task: str
    config: dict[str, Any] = {}


class Parent(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class Recipe(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str
    kind: str = Field(description="what the recipe's last stage makes (repairer, refiner, tcd, forecaster)")
    skeleton: str = Field("cmu25", description="the skeleton every stage trains for; it picks the data set")
    description: str
    parents: dict[str, Parent] = Field({}, description="shipped models the recipe starts from, with the sha256 of their weights")
    stages: list[Stage] = Field(min_length=1)


def recipes_root() -> Path:
    return Path(str(resources.files("posefix.recipes")))


def available_recipes() -> list[str]:
    return sorted(p.stem for p in recipes_root().glob("*.json"))


def load_recipe(name_or_path: str | Path) -> tuple[Recipe, str]:
    """The recipe and the sha256 of its file: a shipped name (``cmu25-repairer``) or a JSON file."""
    path = Path(name_or_path)
    if not path.is_file():
        path = recipes_root() / f"{name_or_path}.json"
        if not path.is_file():
            raise PosefixInputError(f"no recipe {str(name_or_path)!r}: not a file, and the package's recipes are "
                                    f"{', '.join(available_recipes())}")
    text = path.read_text()
    try:
        recipe = Recipe.model_validate_json(text)
    except ValidationError as exc:
        reasons = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise PosefixInputError(f"{path}: not a valid recipe ({reasons})") from None
    tasks = _tasks()
    seen: set[str] = set()
    for stage in recipe.stages:
        if stage.task not in tasks:
            raise PosefixInputError(f"{path}: stage {stage.name!r} runs unknown task {stage.task!r}; tasks: {', '.join(tasks)}")
        if stage.name in seen or stage.name == "final":
            raise PosefixInputError(f"{path}: stage name {stage.name!r} is used twice or reserved")
        seen.add(stage.name)
    return recipe, hashlib.sha256(text.encode()).hexdigest()


def parse_override(text: str) -> tuple[str, str, Any]:
    """``stage.field=value`` or ``*.field=value`` (every stage that has the field); the value is read as JSON
    where it parses, else taken as a string."""
    key, sep, raw = text.partition("=")
    stage, dot, field = key.partition(".")
    if not sep or not dot or not stage or not field:
        raise PosefixInputError(f"--set {text!r}: write STAGE.FIELD=VALUE (or *.FIELD=VALUE for every stage), "
                                "e.g. --set repairer.iterations=10")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return stage, field, value


def resolve_stage(stage: Stage, task: Task, out: Path, outputs: dict[str, Path], overrides, machine: dict) -> BaseModel:
    """The stage's config with its references, the overrides and the machine settings filled in, validated."""
    fields = task.config.model_fields
    values = dict(stage.config)
    for target, field, value in overrides:
        if target in (stage.name, "*") and (field in fields or target == stage.name):
            values[field] = value
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise PosefixInputError(f"stage {stage.name!r} ({stage.task}) has no setting {', '.join(map(repr, unknown))}; "
                                f"its settings: {', '.join(fields)}")
    values.update({k: v for k, v in machine.items() if k in fields and v is not None})
    values["out"] = str(out / stage.name / "final" if task.out_is_model else out / stage.name)
    for key, value in values.items():
        if isinstance(value, str) and value.startswith("@"):
            if value[1:] not in outputs:
                raise PosefixInputError(f"stage {stage.name!r}: {key} = {value!r} names no earlier stage "
                                        f"(earlier: {', '.join(outputs) or 'none'})")
            values[key] = str(outputs[value[1:]])
    try:
        return task.config.model_validate(values)
    except ValidationError as exc:
        reasons = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise PosefixInputError(f"stage {stage.name!r} ({stage.task}): {reasons}") from None


def check_parents(recipe: Recipe, configs: dict[str, BaseModel], outputs: dict[str, Path]) -> dict[str, str]:
    """Every model a stage starts from is an earlier stage's or a declared parent with the declared weights:
    name -> sha256 of the parents' weights."""
    made = {str(path) for path in outputs.values()}
    for stage in recipe.stages:
        for field in MODEL_FIELDS:
            value = getattr(configs[stage.name], field, None)
            if value is not None and str(value) not in made and value not in recipe.parents:
                raise PosefixInputError(f"stage {stage.name!r}: {field} = {value!r} is neither an earlier stage (@name) "
                                        f"nor a parent the recipe declares with its sha256")
    found = {}
    for name, parent in recipe.parents.items():
        folder = resolve(name, parent.kind)
        actual = sha256_of(folder / WEIGHTS)
        if actual != parent.sha256:
            raise PosefixInputError(f"parent {name!r} ({folder}) has weights with sha256 {actual[:12]}..., the recipe "
                                    f"{recipe.name} was written for {parent.sha256[:12]}...; run that parent's own recipe "
                                    "or update the recipe")
        found[name] = actual
    return found


def code_version() -> dict:
    from posefix import __version__

    version = {"posefix": __version__}
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "posefix"],
                               capture_output=True, text=True, check=True)
        version.update(git_commit=commit.stdout.strip(), git_dirty=bool(dirty.stdout.strip()))
    except (OSError, subprocess.CalledProcessError):
        version["git_commit"] = None  # an installed package outside a checkout
    return version


def data_files(skeleton: str, data: str | None) -> dict:
    """The files the stages may read, with their sha256: the train split of the recipe's data set, and its
    validation split where it has one (no stage reads a test split)."""
    from posefix.io.dataset import dataset_of, find_root, split_files

    dataset = dataset_of(skeleton)
    out = {}
    for split in ("train",) + ((dataset.validation,) if dataset.validation else ()):
        root = find_root(data, skeleton, split)
        out.setdefault(str(root), {}).update({str(f.relative_to(root)): sha256_of(f) for f in split_files(root, split, skeleton)})
    return out


def cpu_model() -> str | None:
    """The CPU's name (Linux reports it in /proc/cpuinfo, where ``platform.processor()`` is empty)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_record(threads: int | None) -> dict:
    """The machine a run's wall times belong to; whether its CPU has bfloat16 arithmetic decides the precision the
    bfloat16 recipes train in (``posefix.train.loop.forward_precision``), and with it much of their time."""
    import os

    return {"machine": platform.machine(), "processor": cpu_model(), "cpus": os.cpu_count(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(), "native_bfloat16": native_bfloat16("cpu"),
            "torch_threads": threads or torch.get_num_threads(), "torch": torch.__version__,
            "python": platform.python_version(), "cuda": torch.cuda.is_available()}


def _comparable(config: dict) -> dict:
    return {k: v for k, v in config.items() if k not in MACHINE_FIELDS}


def _write_json(path: Path, value) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(value, indent=1) + "\n"))


def run_recipe(name_or_path: str | Path, out: str | Path, *, resume: bool = False, overrides=(), data: str | None = None,
               threads: int | None = None, device: str | None = None, progress: bool = True,
               log: Callable[[str], None] = print) -> Path:
    """Run every stage of a recipe into ``out``; returns ``out/final``, the model with its provenance."""
    recipe, recipe_sha = load_recipe(name_or_path)
    tasks = _tasks()
    out = Path(out)
    parsed = [parse_override(o) if isinstance(o, str) else tuple(o) for o in overrides]
    for target, field, _ in parsed:
        if target != "*" and target not in {s.name for s in recipe.stages}:
            raise PosefixInputError(f"--set {target}.{field}: recipe {recipe.name} has no stage {target!r} "
                                    f"(stages: {', '.join(s.name for s in recipe.stages)})")
    state_path = out / STATE
    state = json.loads(state_path.read_text()) if state_path.is_file() else None
    if state is not None and not resume:
        raise PosefixInputError(f"{out} already holds a run of recipe {state['recipe']!r}; pass --resume to continue it, "
                                "or choose another --out")
    if state is not None and state["recipe"] != recipe.name:
        raise PosefixInputError(f"{out} holds a run of recipe {state['recipe']!r}, not {recipe.name!r}")
    if state is None:
        state = {"recipe": recipe.name, "stages": {}}

    if threads:
        torch.set_num_threads(threads)
    machine = {"data": data, "threads": threads, "device": device}
    outputs: dict[str, Path] = {}
    configs: dict[str, BaseModel] = {}
    for stage in recipe.stages:
        configs[stage.name] = resolve_stage(stage, tasks[stage.task], out, outputs, parsed,
                                            {"skeleton": recipe.skeleton, **machine})
        outputs[stage.name] = out / stage.name / "final"  # every stage's model lands there
    parents = check_parents(recipe, configs, outputs)
    started = time.time()
    # The code this process runs is the checkout as it was when it started (its modules are imported then): that is
    # what a stage records, and a checkout that moved meanwhile is recorded beside it.
    running_code = code_version()
    running_machine = machine_record(threads)  # a stage kept from an earlier run keeps the machine it ran on
    records = []
    for number, stage in enumerate(recipe.stages, 1):
        config = configs[stage.name]
        resolved = json.loads(config.model_dump_json())
        done = state["stages"].get(stage.name)
        folder = out / stage.name
        if done is not None and _comparable(done["config"]) == _comparable(resolved) and (Path(done["output"]) / WEIGHTS).is_file():
            log(f"[{number}/{len(recipe.stages)}] {stage.name}: done earlier ({done['wall_time_s']:.0f} s), kept")
            records.append(done)
            continue
        _check_folder(folder, resolved, resume, tasks[stage.task].config)
        log(f"[{number}/{len(recipe.stages)}] {stage.name} ({stage.task}), {time.time() - started:.0f} s into the recipe")
        folder.mkdir(parents=True, exist_ok=True)
        _write_json(folder / "stage.json", resolved)
        stage_started = time.time()
        output = Path(tasks[stage.task].run(config, resume=resume, progress=progress))
        record = {"name": stage.name, "task": stage.task, "config": resolved, "output": str(output),
                  "weights_sha256": sha256_of(output / WEIGHTS),
                  "wall_time_s": round(_wall_time(stage.task, output, stage_started), 1),
                  "code": running_code, "machine": running_machine}
        state["stages"][stage.name] = record
        _write_json(state_path, state)
        records.append(record)

    final = out / "final"
    last = Path(records[-1]["output"])
    if final.exists():
        shutil.rmtree(final)
    shutil.copytree(last, final, ignore=shutil.ignore_patterns("checkpoint*", "*.log"))
    provenance = {
        "recipe": recipe.name, "recipe_sha256": recipe_sha, "kind": recipe.kind,
        "overrides": [f"{t}.{f}={json.dumps(v)}" for t, f, v in parsed],
        "parents": parents, "stages": records, "data": data_files(recipe.skeleton, data), "machine": running_machine,
        "code": running_code, "wall_time_s": round(sum(r["wall_time_s"] for r in records), 1),
        "weights_sha256": sha256_of(final / WEIGHTS),
    }
    if code_version() != running_code:
        provenance["checkout_at_end"] = code_version()
    _write_json(final / PROVENANCE, provenance)
    log(f"recipe {recipe.name}: {len(records)} stages, {provenance['wall_time_s'] / 60:.1f} min of stage time; wrote {final}")
    return final


def _check_folder(folder: Path, resolved: dict, resume: bool, config_class: type[BaseModel]) -> None:
    """A stage folder left by an earlier run continues only with --resume and with the same settings (a setting
    the earlier run's code did not have yet counts as the same when it is at its default)."""
    if not folder.exists() or not any(folder.iterdir()):
        return
    if not resume:
        raise PosefixInputError(f"{folder} is not empty; pass --resume to continue the run, or choose another --out")
    defaults = json.loads(config_class.model_construct().model_dump_json())
    for name in ("stage.json", "train_config.json"):
        if (folder / name).is_file():
            earlier = json.loads((folder / name).read_text())
            changed = sorted(k for k in set(earlier) | set(resolved) if k not in MACHINE_FIELDS
                             and earlier.get(k, defaults.get(k)) != resolved.get(k))
            if changed:
                raise PosefixInputError(f"{folder} was run with other settings ({', '.join(changed)}); remove it or "
                                        "choose another --out")
            return


def _wall_time(task: str, output: Path, started: float) -> float:
    """The time this call took; for a training task at least its own record, which counts the time before a resume
    too (but not what the task did after its training loop, e.g. a strength search)."""
    took = time.time() - started
    if task.startswith("train-"):
        return max(took, float(json.loads((output / CONFIG).read_text())["training"]["wall_time_s"]))
    return took
