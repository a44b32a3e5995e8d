"""The Meta-Controller network: config, input contract, model, adapter slots and step-wise inference."""

from .adapters import (
    adaptive_parameters,
    count_parameters,
    extract_adapter,
    freeze_shared,
    model_for_new_slot,
    model_from_adapter,
)
from .batch import GLOBAL, HINGE, PAD, SLIDE, EpisodeBatch, TokenLayout
from .config import ModelConfig
from .inference import DemoCache, StepPolicy, prepare
from .model import MetaController

__all__ = [
    "GLOBAL",
    "HINGE",
    "PAD",
    "SLIDE",
    "DemoCache",
    "EpisodeBatch",
    "MetaController",
    "ModelConfig",
    "StepPolicy",
    "TokenLayout",
    "adaptive_parameters",
    "count_parameters",
    "extract_adapter",
    "freeze_shared",
    "model_for_new_slot",
    "model_from_adapter",
    "prepare",
]
