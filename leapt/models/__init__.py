"""The four methods behind one interface (:class:`leapt.models.base.WorldModel`)."""

from __future__ import annotations

from leapt.config import METHODS
from leapt.models.base import ModelConfig, WorldModel
from leapt.models.deterministic import DeterministicModel
from leapt.models.leapt import LeaptModel
from leapt.models.mssm import MSSMModel
from leapt.spec import ModalitySpec


def build_model(method: str, specs: list[ModalitySpec], cfg: ModelConfig) -> WorldModel:
    """A fresh model of ``method`` (one of :data:`METHODS`) for the task described by ``specs``."""
    if method == "leapt_gru":
        return LeaptModel(specs, cfg, "gru")
    if method == "leapt_transformer":
        return LeaptModel(specs, cfg, "transformer")
    if method == "baseline_s":
        return MSSMModel(specs, cfg)
    if method == "baseline_d":
        return DeterministicModel(specs, cfg)
    raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")


__all__ = ["METHODS", "ModelConfig", "WorldModel", "build_model"]
