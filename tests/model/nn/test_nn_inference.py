"""Step-wise serving inference equals the full-window forward pass."""

from __future__ import annotations

import pytest
import torch

from metacontroller.model.nn.batch import PAD, EpisodeBatch, TokenLayout
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.inference import StepPolicy, prepare
from metacontroller.model.nn.model import MetaController


def layout_and_demos(config: ModelConfig, S: int = 3) -> tuple[TokenLayout, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(11)
    J = 5
    layout = TokenLayout(
        kind=torch.tensor([1, 1, 0, 2, PAD]), actuated=torch.tensor([True, True, False, False, False]),
        position=torch.tensor([0, 1, 2, 3, 0]), embodiment=1, task=0,
    )
    states = torch.randn(1, S, config.history, J, 3, generator=gen)
    actions = (torch.rand(1, S, config.history, J, generator=gen) * 2 - 1) * layout.actuated.float()
    return layout, states, actions


def full_window_prediction(model: MetaController, layout: TokenLayout, support_states: torch.Tensor,
                           support_actions: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
    """forward's prediction at the last step of ``window`` (L, J, 3), right-padded to T as in training."""
    T = model.config.history
    L, J, _ = window.shape
    query = torch.zeros(1, 1, T, J, 3)
    query[0, 0, :L] = window
    row = lambda t: t.view(1, J)  # noqa: E731
    batch = EpisodeBatch(
        kind=row(layout.kind), actuated=row(layout.actuated), group=row(layout.group),
        position=row(layout.position), embodiment=torch.tensor([layout.embodiment]),
        task=torch.tensor([layout.task]), support_states=support_states, support_actions=support_actions,
        support_valid=torch.ones(1, support_states.shape[1], T, dtype=torch.bool),
        query_states=query, query_actions=torch.zeros(1, 1, T, J),
        query_valid=(torch.arange(T) < L).view(1, 1, T),
    )
    batch.check(model.config.max_tokens)
    with torch.no_grad():
        return model.predict(batch)[0, 0, L - 1]


@pytest.mark.parametrize("inference_mode", [True, False])
def test_step_equals_full_window(config: ModelConfig, model: MetaController, inference_mode: bool) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    cache = prepare(model, support_states, support_actions, layout)
    policy = StepPolicy(model, cache)
    states = torch.randn(config.history + 3, 5, 3, generator=torch.Generator().manual_seed(12))
    # Shorter than, equal to, then past the history (the window slides).
    checked = {2, config.history, config.history + 3}
    for episode in range(2):
        policy.reset()
        for t in range(1, len(states) + 1):
            with torch.inference_mode(inference_mode):
                action = policy.step(states[t - 1] + episode)
            if t in checked:
                window = states[max(0, t - config.history):t] + episode
                expected = full_window_prediction(model, layout, support_states, support_actions, window)
                torch.testing.assert_close(action, expected, rtol=0, atol=1e-5)


def test_reset_forgets_history(config: ModelConfig, model: MetaController) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    policy = StepPolicy(model, prepare(model, support_states, support_actions, layout))
    first = torch.randn(5, 3)
    fresh = policy.step(first)
    policy.step(torch.randn(5, 3))
    policy.reset()
    torch.testing.assert_close(policy.step(first), fresh)
