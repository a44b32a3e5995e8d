"""MetaMorph-style baseline network: a modular transformer over joint-level tokens, shared across bodies.

As in MetaMorph (Gupta et al., 2022), the policy is Markovian: at each step the tokens of the current state
attend to each other (across joints, bidirectionally), and a shared per-token head gives each joint's
action. Each token kind has its own shared projection, a learned embedding of the token's index is shared
by every embodiment (MetaMorph's limb-order position embedding) and actuated tokens get a learned vector,
so one network serves every robot, seen or not. Torch only: it trains from a token file on a machine
without MuJoCo (`metacontroller.model.train.metamorph`).
"""

from dataclasses import dataclass

import torch
from torch import nn

from metacontroller.model.nn.batch import GLOBAL, HINGE, SLIDE, EpisodeBatch
from metacontroller.model.nn.bc import bc_loss, windows
from metacontroller.model.nn.blocks import Stack, dropout
from metacontroller.model.nn.config import ModelConfig


@dataclass(frozen=True)
class MetaMorphConfig:
    hidden: int = 128
    """Hidden size (our CPU backbone's)."""
    heads: int = 4
    blocks: int = 6
    """Transformer blocks: about as many as our backbone's state path and policy together (4 stacks x 2)."""
    dropout: float = 0.1
    max_tokens: int = ModelConfig.max_tokens

    def model_config(self) -> ModelConfig:
        return ModelConfig(hidden=self.hidden, heads=self.heads, blocks=self.blocks, dropout=self.dropout,
                           drop_path=0.0, max_tokens=self.max_tokens)  # fmt: skip


class MetaMorph(nn.Module):
    def __init__(self, config: MetaMorphConfig) -> None:
        super().__init__()
        D = config.hidden
        self.config = config
        self.proj_slide = nn.Linear(3, D)
        self.proj_hinge = nn.Linear(3, D)
        self.proj_global = nn.Linear(3, D)
        self.position_embedding = nn.Parameter(torch.randn(config.max_tokens, D) * 0.02)
        self.actuated_embedding = nn.Parameter(torch.randn(D) * 0.02)
        self.trunk = Stack(config.model_config(), n_slots=0)
        self.head = nn.Linear(D, 1)

    def forward(self, states: torch.Tensor, kind: torch.Tensor, actuated: torch.Tensor,
                position: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
        """states (B, M, J, 3) at M independent steps, layout (B, J) -> per-token actions (B, M, J).

        Packed instances (`group`) attend only within themselves; padding (kind -1) embeds to 0.
        """
        B, M, J, _ = states.shape
        k = kind.view(B, 1, J, 1)
        x = torch.where(k == SLIDE, self.proj_slide(states),
                        torch.where(k == HINGE, self.proj_hinge(states),
                                    torch.where(k == GLOBAL, self.proj_global(states), 0.0)))  # (B, M, J, D)
        token = self.position_embedding[position] + actuated.unsqueeze(-1) * self.actuated_embedding
        x = dropout(x + token.unsqueeze(1), self.config.dropout, self.training)  # token: (B, J, D)
        same = (group.unsqueeze(2) == group.unsqueeze(1)) & (group != -1).unsqueeze(1)  # (B, J, J)
        # A padding token attends to itself only, so no row of the mask is empty (SDPA would give NaN).
        mask = same | torch.eye(J, dtype=torch.bool, device=states.device)
        mask = mask.unsqueeze(1).expand(B, M, J, J).reshape(B * M, 1, J, J)  # (B*M, 1, J, J)
        y = self.trunk(x, mask=mask)  # (B, M, J, D)
        return torch.tanh(self.head(y)).squeeze(-1)  # (B, M, J)

    def loss(self, batch: EpisodeBatch) -> torch.Tensor:
        """BC loss over every step of every window of the batch (each step is an independent sample)."""
        states, actions, valid = windows(batch)
        B, N, T, J, F = states.shape
        pred = self(states.reshape(B, N * T, J, F), batch.kind, batch.actuated, batch.position, batch.group)
        return bc_loss(pred.view(B, N, T, J), actions, valid, batch.actuated)
