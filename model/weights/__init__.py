"""The shipped meta-trained backbone (safetensors + config) and its loader."""

from metacontroller.model.weights.backbone import SHIPPED, Backbone, SeenEmbodiment, load_backbone

__all__ = ["SHIPPED", "Backbone", "SeenEmbodiment", "load_backbone"]
