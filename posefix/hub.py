"""Save and load models: safetensors weights + pydantic config + model card; the pretrained registry.

A model folder holds ``model.safetensors``, ``config.json`` (architecture,
schedule, skeleton, fps, window, normalisation, format version, sha256 of the
weights) and ``CARD.md``. Loading is strict: a missing, extra or mis-shaped
tensor, a checksum mismatch or a newer format version is an error.
"""

from __future__ import annotations

import hashlib
import json
import os
from importlib import resources
from pathlib import Path

import torch
from pydantic import ValidationError
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from posefix.errors import PosefixWeightsError
from posefix.io.atomic import atomic_write

WEIGHTS = "model.safetensors"
CONFIG = "config.json"
CARD = "CARD.md"


def _model_classes():
    # Every model class registers itself when posefix is imported (posefix.models.base).
    from posefix.models.base import FORMAT_VERSION, REGISTRY

    return REGISTRY, FORMAT_VERSION


def pretrained_root() -> Path:
    return Path(str(resources.files("posefix.pretrained")))


def available() -> list[dict]:
    """Shipped models: name, kind, folder and the card's first lines."""
    out = []
    for folder in sorted(pretrained_root().iterdir()):
        if (folder / CONFIG).is_file():
            config = json.loads((folder / CONFIG).read_text())
            card = (folder / CARD).read_text() if (folder / CARD).is_file() else ""
            out.append({"name": folder.name, "kind": config.get("kind", "?"), "path": folder,
                        "skeleton": config.get("skeleton"), "fps": config.get("fps"), "card": card})
    return out


def resolve(name_or_path: str | os.PathLike, kind: str) -> Path:
    """A folder from a path, a shipped folder name ("cmu25-repairer") or a skeleton name ("cmu25")."""
    path = Path(name_or_path)
    if path.is_dir():
        return path
    shipped = [m for m in available() if m["kind"] == kind]
    name = str(name_or_path)
    # A skeleton name picks its offline model ("cmu25" -> cmu25-repairer) before any other of that skeleton
    # (cmu25-stream-repairer).
    for entry in sorted(shipped, key=lambda m: m["name"] != f"{name}-{kind}"):
        if entry["name"] == name or entry["skeleton"] == name:
            return entry["path"]
    names = ", ".join(m["name"] for m in shipped) or "none"
    raise PosefixWeightsError(f"no {kind} called {str(name_or_path)!r}: not a folder, and the shipped {kind}s are: {names}")


def stream_model(name_or_path: str | os.PathLike, kind: str = "repairer") -> str | os.PathLike:
    """The model a live stream plays for ``name_or_path``: for a skeleton name, its shipped stream model
    ("cmu25" -> cmu25-stream-repairer, a network small enough for a frame's latency budget) where there is one;
    any other name or folder as given."""
    name = str(name_or_path)
    streamed = f"{name}-stream-{kind}"
    if not Path(name).is_dir() and any(m["name"] == streamed and m["kind"] == kind for m in available()):
        return streamed
    return name_or_path


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _storage_dtype(tensor: torch.Tensor) -> torch.Tensor:
    return tensor.half() if tensor.is_floating_point() else tensor


def save_pretrained(model, path: str | os.PathLike, card: str | None = None) -> Path:
    """Write weights, config (with the weights' sha256) and card into ``path``."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    # Half precision halves the shipped file; loading casts back to the network's dtype.
    state = {prefix + k: _storage_dtype(v.detach().contiguous().cpu())
             for prefix, module in model.weight_parts().items() for k, v in module.state_dict().items()}
    atomic_write(path / WEIGHTS, lambda tmp: save_file(state, tmp))
    model.config = model.config.model_copy(update={"weights_sha256": sha256_of(path / WEIGHTS)})
    atomic_write(path / CONFIG, lambda tmp: Path(tmp).write_text(model.config.model_dump_json(indent=1) + "\n"))
    if card is not None:
        atomic_write(path / CARD, lambda tmp: Path(tmp).write_text(card))
    return path


def load_config(folder: Path, expected_kind: str):
    classes, format_version = _model_classes()
    config_path = folder / CONFIG
    if not config_path.is_file():
        raise PosefixWeightsError(f"{folder}: no {CONFIG}; a model folder holds {WEIGHTS}, {CONFIG} and {CARD}")
    try:
        raw = json.loads(config_path.read_text())
    except json.JSONDecodeError as exc:
        raise PosefixWeightsError(f"{config_path}: not valid JSON ({exc})") from None
    version = raw.get("format_version")
    if not isinstance(version, int) or version > format_version:
        raise PosefixWeightsError(
            f"{config_path}: format version {version!r} is newer than this posefix understands ({format_version}); upgrade posefix"
        )
    kind = raw.get("kind")
    if kind != expected_kind:
        raise PosefixWeightsError(f"{config_path}: this folder holds a {kind!r}, not a {expected_kind!r}")
    if kind not in classes:
        raise PosefixWeightsError(f"{config_path}: unknown model kind {kind!r}; this posefix knows {', '.join(classes)}")
    model_class, config_class = classes[kind]
    try:
        return model_class, config_class.model_validate(raw)
    except ValidationError as exc:
        reasons = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'config'}: {e['msg']}" for e in exc.errors())
        raise PosefixWeightsError(f"{config_path}: invalid configuration: {reasons}") from None


def load_pretrained(name_or_path: str | os.PathLike, expected_kind: str, verify: bool = True):
    """Build the model a folder describes and load its weights strictly."""
    folder = resolve(name_or_path, expected_kind)
    model_class, config = load_config(folder, expected_kind)
    weights = folder / WEIGHTS
    if not weights.is_file():
        raise PosefixWeightsError(f"{folder}: no {WEIGHTS} (weights load only from safetensors files)")
    if verify and config.weights_sha256 and sha256_of(weights) != config.weights_sha256:
        raise PosefixWeightsError(f"{weights}: sha256 does not match config.json; the file is corrupted or was replaced")
    try:
        state = load_file(weights)
    except (SafetensorError, OSError, ValueError) as exc:
        raise PosefixWeightsError(f"{weights}: not a readable safetensors file ({exc})") from None
    model = model_class(config)
    parts = model.weight_parts()
    # Longest prefix first, so that the network's unprefixed names take what no other part claims.
    prefixes = sorted(parts, key=len, reverse=True)
    owner = {k: next(p for p in prefixes if k.startswith(p)) for k in state}
    for prefix, module in parts.items():
        expected = module.state_dict()
        own = {k[len(prefix):]: v for k, v in state.items() if owner[k] == prefix}
        own = {k: v.to(expected[k].dtype) if k in expected else v for k, v in own.items()}
        try:
            module.load_state_dict(own, strict=True)
        except RuntimeError as exc:
            raise PosefixWeightsError(f"{weights}: the tensors do not fit the configured network:\n{exc}") from None
    model.network.eval()
    return model


def save_state(path: Path, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    """A training checkpoint: tensors in safetensors, the rest as JSON beside them."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp))
    atomic_write(path.with_suffix(".json"), lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1)))


def load_state(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    try:
        tensors = load_file(path)
    except (SafetensorError, OSError) as exc:
        raise PosefixWeightsError(f"{path}: cannot read checkpoint ({exc})") from None
    return tensors, json.loads(path.with_suffix(".json").read_text())
