"""Input contract of the network: one batch of episodes (support demos + query segments)."""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch

# Token kinds (EpisodeBatch.kind); each kind has its own input projection.
SLIDE, HINGE, GLOBAL, PAD = 0, 1, 2, -1


@dataclass
class EpisodeBatch:
    """B episodes of S support and Q query windows of T steps over J tokens.

    Small embodiments are packed along J: ``group`` tells the packed instances apart, and f_s attends only
    within a group. All packed instances of a row share ``embodiment`` and ``task``.
    Windows shorter than T are right-padded: the valid steps are a prefix at positions 0..len-1, which is
    also what the step-wise inference uses (see ``check``).
    """

    kind: torch.Tensor
    """LongTensor [B, J]: 0 slide joint, 1 hinge joint, 2 global/extras token, -1 padding."""
    actuated: torch.Tensor
    """BoolTensor [B, J]: the token receives an action."""
    group: torch.Tensor
    """LongTensor [B, J]: packed instance index within the row, -1 for padding."""
    position: torch.Tensor
    """LongTensor [B, J]: index of the token inside its own embodiment (for p_s^E), 0 for padding."""
    embodiment: torch.Tensor
    """LongTensor [B]: embodiment adapter slot of the row."""
    task: torch.Tensor
    """LongTensor [B]: (embodiment, task) adapter slot of the row."""
    support_states: torch.Tensor
    """FloatTensor [B, S, T, J, 3]: normalized token features of the demonstrations."""
    support_actions: torch.Tensor
    """FloatTensor [B, S, T, J]: per-token action in [-1, 1], 0 for unactuated tokens."""
    support_valid: torch.Tensor
    """BoolTensor [B, S, T]."""
    query_states: torch.Tensor
    """FloatTensor [B, Q, T, J, 3]."""
    query_actions: torch.Tensor
    """FloatTensor [B, Q, T, J]: regression targets."""
    query_valid: torch.Tensor
    """BoolTensor [B, Q, T]."""

    def to(self, device: torch.device | str) -> EpisodeBatch:
        """Copy of the batch with every tensor on ``device``."""
        return EpisodeBatch(**{f.name: getattr(self, f.name).to(device) for f in fields(self)})

    def check(self, max_tokens: int | None = None) -> None:
        """Raise ValueError when shapes disagree or padding breaks the contract (data pipelines, tests)."""
        B, S, T, J, _ = self.support_states.shape
        Q = self.query_states.shape[1]
        expected = {
            "kind": (B, J), "actuated": (B, J), "group": (B, J), "position": (B, J),
            "embodiment": (B,), "task": (B,),
            "support_states": (B, S, T, J, 3), "support_actions": (B, S, T, J), "support_valid": (B, S, T),
            "query_states": (B, Q, T, J, 3), "query_actions": (B, Q, T, J), "query_valid": (B, Q, T),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got != shape:
                raise ValueError(f"EpisodeBatch.{name} has shape {got}, expected {shape}")
        for name in ("support_valid", "query_valid"):
            valid = getattr(self, name)
            # Causal stacks never look ahead, so a valid prefix keeps padded steps out of valid outputs.
            if bool((valid[..., 1:] & ~valid[..., :-1]).any()):
                raise ValueError(f"EpisodeBatch.{name} must be a prefix along T (right padding)")
        if not bool(self.support_valid.flatten(1).any(1).all()):
            raise ValueError("every row needs at least one valid support step")
        pad = self.kind == PAD
        if bool((self.actuated & pad).any()) or bool((self.group[pad] != -1).any()):
            raise ValueError("padding tokens must be unactuated and have group -1")
        if max_tokens is not None and int(self.position.max()) >= max_tokens:
            raise ValueError(f"position {int(self.position.max())} exceeds max_tokens={max_tokens}")


@dataclass
class TokenLayout:
    """Token layout of one embodiment instance for serving: the [J] fields of EpisodeBatch plus its slots."""

    kind: torch.Tensor
    """LongTensor [J]."""
    actuated: torch.Tensor
    """BoolTensor [J]."""
    position: torch.Tensor
    """LongTensor [J]."""
    embodiment: int = 0
    """Embodiment adapter slot."""
    task: int = 0
    """(Embodiment, task) adapter slot."""

    @property
    def group(self) -> torch.Tensor:
        """One instance per layout: group 0, -1 on padding."""
        return torch.where(self.kind == PAD, -1, 0)
