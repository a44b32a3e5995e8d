"""Stepping K sessions of one adapter together (``step_many``) equals stepping each alone."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.inference import prepare
from metacontroller.model.nn.model import MetaController
from metacontroller.model.nn.serving import FastStepPolicy, ServingModel, step_many

from .test_nn_inference import layout_and_demos


@pytest.mark.parametrize("blocks", [1, 2])
def test_step_many_equals_each_step(config: ModelConfig, perturb, blocks: int) -> None:
    torch.manual_seed(0)
    model = MetaController(replace(config, blocks=blocks))
    for slot in range(2):
        perturb(model, None, slot)
    model.eval()
    layout, support_states, support_actions = layout_and_demos(model.config)
    serving = ServingModel.build(model, prepare(model, support_states, support_actions, layout))
    K, T = 4, model.config.history
    batched = [FastStepPolicy(serving) for _ in range(K)]
    alone = [FastStepPolicy(serving) for _ in range(K)]
    gen = torch.Generator().manual_seed(7)
    # Sessions start at different steps and reset at different times, so windows are ragged at first,
    # equal once all are past the history, and ragged again after each reset.
    resets = {(3, 1), (T + 2, 0), (T + 2, 2), (2 * T, 3)}
    ragged = equal = 0
    for t in range(2 * T + 3):
        active = [k for k in range(K) if t >= k]  # session k joins at step k
        for k in active:
            if (t, k) in resets:
                batched[k].reset()
                alone[k].reset()
        states = torch.randn(len(active), 5, 3, generator=gen)
        lengths = {min(batched[k].length + 1, T) for k in active}
        ragged, equal = ragged + (len(lengths) > 1), equal + (len(lengths) == 1)
        actions = step_many([batched[k] for k in active], states)
        for row, k in enumerate(active):
            torch.testing.assert_close(actions[row], alone[k].step(states[row]), rtol=0, atol=1e-5)
    assert ragged and equal


def test_step_many_needs_one_serving_model(config: ModelConfig, model: MetaController) -> None:
    layout, support_states, support_actions = layout_and_demos(config)
    cache = prepare(model, support_states, support_actions, layout)
    a, b = FastStepPolicy(ServingModel.build(model, cache)), FastStepPolicy(ServingModel.build(model, cache))
    with pytest.raises(ValueError, match="one ServingModel"):
        step_many([a, b], torch.zeros(2, 5, 3))
