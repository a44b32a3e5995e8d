"""Behaviour cloning on episodic batches: the masked action MSE every model here trains with (ours on its
query windows, the baselines on every window of a row).

The baselines learn from the same `EpisodeBatch`es as the Meta-Controller (`sample_episodes`), so data,
batch size and step counts line up with ours. They have no support set, so they ignore the support/query
split and regress the actions of every window of a row.
"""

import torch

from metacontroller.model.nn.batch import EpisodeBatch


def windows(batch: EpisodeBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Support and query windows of a row together: states (B, N, T, J, 3), actions (B, N, T, J), valid
    (B, N, T)."""
    states = torch.cat([batch.support_states, batch.query_states], dim=1)  # (B, S+Q, T, J, 3)
    actions = torch.cat([batch.support_actions, batch.query_actions], dim=1)  # (B, S+Q, T, J)
    valid = torch.cat([batch.support_valid, batch.query_valid], dim=1)  # (B, S+Q, T)
    return states, actions, valid


def bc_loss(pred: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor,
            actuated: torch.Tensor) -> torch.Tensor:
    """MSE over actuated tokens of valid steps: pred, actions (B, N, T, J)."""
    weight = (valid.unsqueeze(-1) & actuated[:, None, None, :]).float()  # (B, N, T, J)
    error = pred.float() - actions  # fp32 loss even under bf16 autocast
    return (error.square() * weight).sum() / weight.sum().clamp(min=1.0)
