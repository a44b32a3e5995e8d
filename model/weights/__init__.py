"""The shipped meta-trained backbone (safetensors + config) and its loader."""

from metacontroller.model.weights.backbone import SHIPPED, Backbone, SeenEmbodiment

__all__ = ["SHIPPED", "Backbone", "SeenEmbodiment"]
