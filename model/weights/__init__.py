"""The shipped meta-trained backbone (safetensors + config) and its loader."""

from metacontroller.model.weights.backbone import (
    SHIPPED,
    Backbone,
    SeenEmbodiment,
    any_task_name,
    load_backbone,
)

__all__ = ["SHIPPED", "Backbone", "SeenEmbodiment", "any_task_name", "load_backbone"]
