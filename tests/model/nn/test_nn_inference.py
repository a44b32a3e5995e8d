"""Step-wise serving inference (reference and fast path) equals the full-window forward pass."""

from __future__ import annotations

import copy
from dataclasses import replace

import pytest
import torch

from metacontroller.model.nn.batch import PAD, EpisodeBatch, TokenLayout
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.inference import StepPolicy, prepare
from metacontroller.model.nn.model import MetaController
from metacontroller.model.nn.serving import FastStepPolicy, ServingModel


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


def perturbed_model(config: ModelConfig, perturb, blocks: int) -> MetaController:
    torch.manual_seed(0)
    model = MetaController(replace(config, blocks=blocks))
    for slot in range(2):
        perturb(model, None, slot)
    return model.eval()


@pytest.mark.parametrize("blocks", [1, 2])
@pytest.mark.parametrize("padded", [True, False])
def test_fast_step_equals_full_window(config: ModelConfig, perturb, blocks: int, padded: bool) -> None:
    model = perturbed_model(config, perturb, blocks)
    layout, support_states, support_actions = layout_and_demos(model.config)
    if not padded:  # every token sees every token: f_s runs without a mask
        layout = replace(layout, kind=torch.tensor([1, 1, 0, 2, 0]), position=torch.arange(5))
    cache = prepare(model, support_states, support_actions, layout)
    policy = FastStepPolicy(ServingModel.build(model, cache))
    assert (policy.serving.structure_mask is None) == (not padded)
    T = model.config.history
    states = torch.randn(T + 3, 5, 3, generator=torch.Generator().manual_seed(12))
    # The first step, a partial window, a full one, then past the history (the ring buffer wraps).
    checked = {1, 2, T, T + 1, T + 3}
    for episode in range(2):
        policy.reset()
        for t in range(1, len(states) + 1):
            action = policy.step(states[t - 1] + episode)
            if t in checked:
                window = states[max(0, t - T):t] + episode
                expected = full_window_prediction(model, layout, support_states, support_actions, window)
                torch.testing.assert_close(action, expected, rtol=0, atol=1e-5)


def test_temperature_scales_sigmas_logits(config: ModelConfig, perturb) -> None:
    model = perturbed_model(config, perturb, 1)
    layout, support_states, support_actions = layout_and_demos(model.config)
    sharp = copy.deepcopy(model)  # the same network with sigma's query projection, so its logits, x3
    with torch.no_grad():
        sharp.sigma.q.weight.mul_(3.0)
        sharp.sigma.q.bias.mul_(3.0)
    cache = prepare(model, support_states, support_actions, layout, temperature=3.0)
    fast, reference = FastStepPolicy(ServingModel.build(model, cache)), StepPolicy(model, cache)
    plain = StepPolicy(model, prepare(model, support_states, support_actions, layout))
    states = torch.randn(config.history + 2, 5, 3, generator=torch.Generator().manual_seed(4))
    for t in range(1, len(states) + 1):
        action = reference.step(states[t - 1])
        window = states[max(0, t - config.history):t]
        expected = full_window_prediction(sharp, layout, support_states, support_actions, window)
        torch.testing.assert_close(action, expected, rtol=0, atol=1e-5)
        torch.testing.assert_close(fast.step(states[t - 1]), expected, rtol=0, atol=1e-5)
        assert not torch.allclose(plain.step(states[t - 1]), expected, atol=1e-4)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="matching temperature must be a positive number"):
            prepare(model, support_states, support_actions, layout, temperature=bad)


def test_invalid_demo_steps_are_dropped(config: ModelConfig, model: MetaController) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    valid = torch.ones(1, 3, config.history, dtype=torch.bool)
    valid[0, 1, 2:] = False  # a short demo window, right-padded
    cache = prepare(model, support_states, support_actions, layout, valid)
    fast = FastStepPolicy(ServingModel.build(model, cache))
    assert fast.serving.values.shape[1] == int(valid.sum())
    assert fast.serving.keys.shape[0] == int(layout.actuated.sum()) * config.heads  # actuated streams only
    reference = StepPolicy(model, cache)
    for state in torch.randn(config.history + 2, 5, 3, generator=torch.Generator().manual_seed(3)):
        torch.testing.assert_close(fast.step(state), reference.step(state), rtol=0, atol=1e-5)


def test_layout_without_actuated_token_is_refused(config: ModelConfig, model: MetaController) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    layout = replace(layout, actuated=torch.zeros(5, dtype=torch.bool))
    with pytest.raises(ValueError, match="no actuated token"):
        prepare(model, support_states, support_actions * 0, layout)


def test_bf16_serving_stays_close(perturb) -> None:
    # CPU-sized model (hidden 128, 4 heads) with 300 demo keys per joint: sigma's reduction is long.
    config = ModelConfig.small(n_embodiment_slots=2, n_task_slots=2)
    model = perturbed_model(config, perturb, config.blocks)
    gen = torch.Generator().manual_seed(5)
    J = 6
    kind = torch.tensor([1, 1, 0, 1, 0, 2])
    layout = TokenLayout(kind=kind, actuated=kind != 2, position=torch.arange(J), embodiment=1, task=1)
    cache = prepare(model, torch.randn(1, 30, config.history, J, 3, generator=gen),
                    torch.rand(1, 30, config.history, J, generator=gen) * 2 - 1, layout)
    fp32 = FastStepPolicy(ServingModel.build(model, cache))
    bf16 = FastStepPolicy(ServingModel.build(model, cache, torch.bfloat16))
    assert bf16.serving.keys.dtype == bf16.serving.f_m[0].qkv[0].dtype == torch.bfloat16
    deviation = 0.0
    for state in torch.randn(config.history + 2, J, 3, generator=gen):
        a, b = fp32.step(state), bf16.step(state)
        assert b.dtype == torch.float32
        deviation = max(deviation, float((a - b).abs().max()))
    assert 0.0 < deviation < 1e-2


def test_fast_reset_forgets_history(config: ModelConfig, model: MetaController) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    cache = prepare(model, support_states, support_actions, layout)
    policy = FastStepPolicy(ServingModel.build(model, cache))
    first = torch.randn(5, 3)
    fresh = policy.step(first)
    for _ in range(config.history + 1):  # wrap the ring buffer
        policy.step(torch.randn(5, 3))
    policy.reset()
    torch.testing.assert_close(policy.step(first), fresh, rtol=0, atol=0)
