"""MJCF -> EmbodimentSpec; state -> joint-level tokens; actuator controls <-> per-token actions."""

from metacontroller.model.embodiment.actions import ActionCodec
from metacontroller.model.embodiment.normalization import Normalizer
from metacontroller.model.embodiment.spec import MAX_TOKENS, TOKEN_FEATURES, EmbodimentSpec, Token
from metacontroller.model.embodiment.tokenizer import StateTokenizer

__all__ = [
    "MAX_TOKENS",
    "TOKEN_FEATURES",
    "ActionCodec",
    "EmbodimentSpec",
    "Normalizer",
    "StateTokenizer",
    "Token",
]
