"""Per-embodiment token normalization, computed from that embodiment's demonstrations.

Features are divided by their max-abs over the demonstrations (a robust percentile, so one spike does not
squash the rest) and clipped. Hinge sin/cos are already in [-1, 1] and pass through. The statistics are
plain data: they serialize to JSON and travel in an adapter's metadata, outside any nn.Module.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np

from metacontroller.model.embodiment.spec import KIND_IDS, TOKEN_FEATURES, EmbodimentSpec

CLIP = 5.0
"""Normalized features are clipped to [-CLIP, CLIP]: states far outside the demonstrations stay bounded."""
PERCENTILE = 99.5
"""Percentile of |feature| used as its scale."""
MIN_SCALE = 1e-3
"""Scale floor for features that never move in the demonstrations (e.g. the invariant root x)."""


@dataclass(frozen=True)
class Normalizer:
    scale: np.ndarray
    """(J, TOKEN_FEATURES) divisor per token feature."""
    clip: float = CLIP

    @classmethod
    def identity(cls, num_tokens: int) -> "Normalizer":
        return cls(scale=np.ones((num_tokens, TOKEN_FEATURES)))

    @classmethod
    def fit(cls, spec: EmbodimentSpec, features: np.ndarray) -> "Normalizer":
        """features: (..., J, TOKEN_FEATURES) token features of the embodiment's demonstrations."""
        flat = np.abs(features.reshape(-1, spec.num_tokens, TOKEN_FEATURES))
        scale = np.maximum(np.percentile(flat, PERCENTILE, axis=0), MIN_SCALE)
        hinge = spec.kind_ids == KIND_IDS["hinge"]
        scale[hinge, :2] = 1.0
        return cls(scale=scale)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return np.clip(features / self.scale, -self.clip, self.clip)

    def to_dict(self) -> dict[str, Any]:
        return {"scale": self.scale.tolist(), "clip": self.clip}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Normalizer":
        return cls(scale=np.asarray(d["scale"], dtype=np.float64), clip=float(d["clip"]))
