"""The methods behind one interface (:class:`leapt.models.base.WorldModel`), built from the method
registry (`leapt.methods.REGISTRY`)."""

from __future__ import annotations

from leapt.methods import METHODS, method
from leapt.models.base import ModelConfig, WorldModel
from leapt.spec import ModalitySpec


def build_model(name: str, specs: list[ModalitySpec], cfg: ModelConfig) -> WorldModel:
    """A fresh model of method ``name`` (one of :data:`METHODS`) for the task described by ``specs``:
    its registry entry's class, built with the entry's options."""
    entry = method(name)
    model = entry.model_class()(specs, cfg, **entry.options)
    model.method = name
    return model


__all__ = ["METHODS", "ModelConfig", "WorldModel", "build_model"]
