"""FS-DT: a causal transformer behaviour-cloned from scratch on the k demonstrations of one task.

The few-shot Decision Transformer baseline of the paper's Table 1, reward-free: with no rewards there is no
return-to-go to condition on, so each step's input is the flattened normalized state (the embodiment's
token features, J x 3) alone. An embodiment-specific linear input head embeds it, a causal transformer
(the project's `Stack`, no adapter slots) attends over the last `history` steps, and an embodiment-specific
output head predicts one action per token (decoded to actuator controls by the `ActionCodec`).
"""

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from metacontroller.model.data.episodes import Demo, EpisodeShape, perturb_states, sample_episodes, tokenize
from metacontroller.model.embodiment import TOKEN_FEATURES, EmbodimentSpec, Normalizer
from metacontroller.model.eval.baselines.common import TokenController
from metacontroller.model.nn.bc import bc_loss, windows
from metacontroller.model.nn.blocks import Stack, dropout
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.train.loop import FitConfig, fit


@dataclass(frozen=True)
class FSDTConfig:
    hidden: int = 128
    """Hidden size (the Decision Transformer's own: 128)."""
    heads: int = 4
    blocks: int = 3
    """Transformer blocks (the Decision Transformer's 3 layers)."""
    history: int = 10
    """Context length in steps (the paper's history window, as ours)."""
    dropout: float = 0.1

    def model_config(self) -> ModelConfig:
        return ModelConfig(hidden=self.hidden, heads=self.heads, blocks=self.blocks, history=self.history,
                           dropout=self.dropout, drop_path=0.0)  # fmt: skip


class FSDT(nn.Module):
    def __init__(self, config: FSDTConfig, num_tokens: int) -> None:
        super().__init__()
        D = config.hidden
        self.config = config
        self.embed = nn.Linear(num_tokens * TOKEN_FEATURES, D)  # embodiment-specific input head
        self.time_embedding = nn.Parameter(torch.randn(config.history, D) * 0.02)
        self.trunk = Stack(config.model_config(), n_slots=0)
        self.head = nn.Linear(D, num_tokens)  # embodiment-specific output head: one action per token

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """states (B, N, T, J, 3) -> per-token actions (B, N, T, J), causal along T."""
        B, N, T, J, F = states.shape
        x = self.embed(states.reshape(B, N, T, J * F)) + self.time_embedding[:T]  # (B, N, T, D)
        x = dropout(x, self.config.dropout, self.training)
        return torch.tanh(self.head(self.trunk(x, causal=True)))  # (B, N, T, J)


class FSDTController(TokenController):
    """Keeps every episode's last `history` normalized states; the action is the prediction at the newest."""

    def __init__(self, model: FSDT, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        super().__init__(spec, normalizer)
        self.model = model
        self.window: deque[torch.Tensor] = deque(maxlen=model.config.history)  # of (K, J, 3)

    def start(self, episodes: int) -> None:
        self.window.clear()

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        self.window.append(states)
        # Positions 0..L-1, as a training window sees its first L steps.
        history = torch.stack(tuple(self.window), dim=1)[:, None]  # (K, 1, L, J, 3)
        return self.model(history)[:, 0, -1]


def train_fsdt(
    spec: EmbodimentSpec,
    demos: Sequence[Demo],
    config: FSDTConfig,
    fit_config: FitConfig,
    select: Callable[[FSDTController], float] | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    state_noise: float = 0.0,
) -> tuple[FSDTController, dict[str, Any]]:
    """Behaviour-clone FS-DT on `demos` (normalizer fitted on them); with `select` (mean return on the
    selection states), keep the best snapshot; `state_noise`: `perturb_states` on every window. Returns the
    controller and training metrics."""
    data = tokenize(spec, demos)
    torch.manual_seed(fit_config.seed)
    model = FSDT(config, spec.num_tokens)
    # One unpacked episode per row: the flat input head is embodiment-specific, so rows cannot be packed.
    shape = EpisodeShape(history=config.history, pack_tokens=1)
    B = fit_config.batch_size

    def sample(rng):
        batch = sample_episodes([data] * B, [0] * B, [0] * B, shape, rng)
        return perturb_states(batch, state_noise, rng, support=True)

    def loss(batch):
        states, actions, valid = windows(batch)
        return bc_loss(model(states), actions, valid, batch.actuated)

    controller = FSDTController(model, spec, Normalizer.from_dict(data.normalizer))
    metrics = fit(model, model.parameters(), sample, loss, fit_config,
                  select=(lambda: select(controller)) if select else None, on_event=on_event)  # fmt: skip
    return controller, metrics
