"""What every shipped model shares: the model-folder format (``posefix.hub``) once, and a registry by kind.

A model class names its kind and config class when it is defined::

    class Repairer(PretrainedModel, kind="repairer", config=RepairerConfig): ...

and so registers itself; ``posefix.hub`` finds the class a folder's ``config.json`` names in the
registry and never imports the models.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from pydantic import BaseModel

# The model-folder layout this posefix writes and reads; a newer one is refused on load.
FORMAT_VERSION = 1

REGISTRY: dict[str, tuple[type, type[BaseModel]]] = {}


class PretrainedModel:
    """Base of every shipped model: ``config``, ``network``, and loading and saving by ``posefix.hub``."""

    kind: ClassVar[str]
    config_class: ClassVar[type[BaseModel]]
    config: BaseModel
    network: torch.nn.Module

    def __init_subclass__(cls, kind: str | None = None, config: type[BaseModel] | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if kind is not None:
            if kind in REGISTRY:
                raise TypeError(f"model kind {kind!r} is registered twice ({REGISTRY[kind][0].__name__}, {cls.__name__})")
            cls.kind, cls.config_class = kind, config
            REGISTRY[kind] = (cls, config)

    @classmethod
    def from_pretrained(cls, name_or_path: str = "cmu25", **kwargs):
        """A shipped model by name ("cmu25", "cmu25-repairer") or a model folder; weights load only from safetensors."""
        from posefix.hub import load_pretrained

        return load_pretrained(name_or_path, expected_kind=cls.kind, **kwargs)

    def save_pretrained(self, path, card: str | None = None):
        """Write weights, config (with the weights' sha256) and card into the folder ``path``."""
        from posefix.hub import save_pretrained

        return save_pretrained(self, path, card=card)

    def weight_parts(self) -> dict[str, torch.nn.Module]:
        """The modules a model folder stores, by the prefix of their tensors' names ("" for the network)."""
        return {"": self.network}
