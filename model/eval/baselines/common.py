"""What the baselines share: a token-space controller and the masked behaviour-cloning loss (their trainer
is `metacontroller.model.train.loop.fit`, the one our fine-tuning uses).

Both baselines learn from the same `EpisodeBatch`es as the Meta-Controller (`sample_episodes`), so data,
batch size and step counts line up with ours. They have no support set, so they ignore the support/query
split and regress the actions of every window of a row.
"""

from abc import ABC, abstractmethod

import numpy as np
import torch

from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer
from metacontroller.model.nn.batch import EpisodeBatch


class TokenController(ABC):
    """The rollout interface (reset / act in actuator space) around a predictor of per-token actions;
    `reset` is for subclasses with a state history."""

    def __init__(self, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        self.spec = spec
        self.normalizer = normalizer
        self.tokenizer = StateTokenizer(spec)
        self.codec = ActionCodec(spec)

    def reset(self) -> None:  # noqa: B027  (a Markovian controller has nothing to reset)
        """New episode."""

    @abstractmethod
    def predict(self, state: torch.Tensor) -> torch.Tensor:
        """Normalized token features (J, 3) of this step -> per-token actions (J,)."""

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        """One control step: state -> actuator controls (nu,), clipped to ctrlrange."""
        features = self.normalizer(self.tokenizer(qpos, qvel, extras)[0])
        with torch.inference_mode():
            tokens = self.predict(torch.from_numpy(features.astype(np.float32))).numpy().astype(np.float64)
        tokens[~self.spec.actuated_mask] = 0.0
        return self.codec.decode(tokens)


def windows(batch: EpisodeBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Support and query windows of a row together: states (B, N, T, J, 3), actions (B, N, T, J), valid
    (B, N, T)."""
    states = torch.cat([batch.support_states, batch.query_states], dim=1)  # (B, S+Q, T, J, 3)
    actions = torch.cat([batch.support_actions, batch.query_actions], dim=1)  # (B, S+Q, T, J)
    valid = torch.cat([batch.support_valid, batch.query_valid], dim=1)  # (B, S+Q, T)
    return states, actions, valid


def bc_loss(pred: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor,
            actuated: torch.Tensor) -> torch.Tensor:
    """MSE over actuated tokens of valid steps (the loss of our meta-training): pred, actions (B, N, T, J)."""
    weight = (valid.unsqueeze(-1) & actuated[:, None, None, :]).float()  # (B, N, T, J)
    return ((pred - actions).square() * weight).sum() / weight.sum().clamp(min=1.0)
