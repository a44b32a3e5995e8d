"""The shipped meta-trained backbone (safetensors + config) and its loader."""

from metacontroller.model.weights.backbone import ANY_TASK, SHIPPED, Backbone, SeenEmbodiment, load_backbone

__all__ = ["ANY_TASK", "SHIPPED", "Backbone", "SeenEmbodiment", "load_backbone"]
