"""Model configuration of the Meta-Controller network (one frozen dataclass, checked on construction)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the Meta-Controller (paper, Sec. 3.2 and Table 5).

    The paper size is ``ModelConfig()``; ``ModelConfig.small()`` is the CPU size.
    """

    hidden: int = 512
    """Hidden size D of every transformer (f_s, f_m, g, sigma, h)."""
    heads: int = 4
    """Attention heads of every self-attention and of the matching cross-attention sigma."""
    blocks: int = 6
    """Blocks per stack. One shared count: f_s, f_m, g and h each have ``blocks`` blocks."""
    mlp_ratio: int = 4
    """MLP width as a multiple of ``hidden``."""
    dropout: float = 0.1
    """Dropout on attention outputs, MLP outputs and embeddings."""
    drop_path: float = 0.1
    """Stochastic-depth rate of the last block of a stack; earlier blocks rise linearly from 0."""
    lora_rank: int = 16
    """Rank of the per-slot LoRA factors on q, k, v, out, fc1, fc2 of f_s and f_m."""
    history: int = 10
    """History window T: the number of time steps f_m, g and h attend over causally."""
    max_tokens: int = 32
    """Most tokens of one embodiment: the length of the positional embedding p_s^E."""
    n_embodiment_slots: int = 1
    """Adapter slots of f_s (theta_s^E), of p_s^E and of the extras projection: one per embodiment."""
    n_task_slots: int = 1
    """Adapter slots of f_m (theta_m^(E,T)): one per (embodiment, task) pair."""

    def __post_init__(self) -> None:
        positive = {
            "hidden": self.hidden,
            "heads": self.heads,
            "blocks": self.blocks,
            "mlp_ratio": self.mlp_ratio,
            "lora_rank": self.lora_rank,
            "history": self.history,
            "max_tokens": self.max_tokens,
            "n_embodiment_slots": self.n_embodiment_slots,
            "n_task_slots": self.n_task_slots,
        }
        for name, value in positive.items():
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ModelConfig.{name} must be a positive int, got {value!r}")
        if self.hidden % self.heads != 0:
            raise ValueError(f"ModelConfig.hidden={self.hidden!r} is not divisible by heads={self.heads!r}")
        for name, rate in {"dropout": self.dropout, "drop_path": self.drop_path}.items():
            if not 0.0 <= rate < 1.0:
                raise ValueError(f"ModelConfig.{name} must be in [0, 1), got {rate!r}")

    @property
    def head_dim(self) -> int:
        """Width of one attention head."""
        return self.hidden // self.heads

    @classmethod
    def small(cls, **overrides: Any) -> ModelConfig:
        """CPU-sized model (hidden 128, 2 blocks); the paper's other settings unless overridden."""
        return cls(**{"hidden": 128, "blocks": 2, **overrides})

    def to_dict(self) -> dict[str, Any]:
        """Plain dict, for the JSON config stored beside weights and adapters."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Inverse of ``to_dict``; unknown keys are an error, so a stale config fails loudly."""
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown ModelConfig fields: {sorted(unknown)!r}")
        return cls(**data)
