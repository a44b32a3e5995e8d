"""Step-wise inference for serving: demo features once, then one new state per control step.

sigma's keys and values depend only on the demonstrations, so ``prepare`` computes them once
(``DemoCache``), for the actuated tokens' streams (see ``model``). ``StepPolicy`` keeps those tokens' f_s
outputs of the last ``history`` steps (f_s is per step, so an old step is never re-encoded) and reruns f_m,
sigma and h over the current window at positions 0..L-1, as a right-padded training window sees them.
Run under ``torch.inference_mode()`` with ``model.eval()``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import torch

from .batch import TokenLayout
from .model import MetaController, actuated_streams, gather_streams


@dataclass(frozen=True)
class DemoCache:
    """Everything the policy needs from the demonstrations and the token layout, computed once."""

    keys: torch.Tensor
    """sigma keys (1, A*H, S*T, hs) of the A actuated tokens."""
    values: torch.Tensor
    """sigma values (1, A*H, S*T, hs)."""
    key_mask: torch.Tensor
    """Valid support steps (1, 1, 1, S*T)."""
    kind: torch.Tensor
    """(1, J)."""
    actuated: torch.Tensor
    """(1, J)."""
    streams: torch.Tensor
    """(1, A) indices of the actuated tokens, in token order."""
    group: torch.Tensor
    """(1, J)."""
    position: torch.Tensor
    """(1, J)."""
    embodiment: torch.Tensor
    """(1,)."""
    task: torch.Tensor
    """(1,)."""


def is_positive_number(value: object) -> bool:
    """Whether ``value`` is a finite positive number (sigma's temperature, the action gain)."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    return number and math.isfinite(value) and value > 0  # type: ignore[arg-type,operator]


@torch.inference_mode()
def prepare(model: MetaController, support_states: torch.Tensor, support_actions: torch.Tensor,
            layout: TokenLayout, support_valid: torch.Tensor | None = None,
            temperature: float = 1.0) -> DemoCache:
    """Encode the demos: support_states (1, S, T, J, 3), support_actions (1, S, T, J), valid (1, S, T).

    ``temperature`` multiplies sigma's attention logits (through its keys): above 1 each step attends to
    fewer demo steps. Training episodes match a query against 4 support windows (40 keys), serving against
    every window of every demo (2,500 for 5 demos), over which the same logits spread far more thinly."""
    if not is_positive_number(temperature):
        raise ValueError(f"matching temperature must be a positive number, got {temperature!r}")
    _, S, T, J, _ = support_states.shape
    device = support_states.device
    if support_valid is None:
        support_valid = torch.ones(1, S, T, dtype=torch.bool, device=device)
    rows = {name: getattr(layout, name).to(device).view(1, J)
            for name in ("kind", "actuated", "group", "position")}
    embodiment = torch.tensor([layout.embodiment], device=device)
    task = torch.tensor([layout.task], device=device)
    if not bool(rows["actuated"].any()):
        raise ValueError("the token layout has no actuated token: there is no action to predict")
    streams, _ = actuated_streams(rows["actuated"])  # (1, A)
    x = model.embed(support_states, rows["kind"], rows["actuated"], rows["position"], embodiment)
    z = gather_streams(model.structure(x, rows["group"], embodiment), streams, 3)  # (1, S, T, A, D)
    m_s = model.motion(z, task)  # (1, S, A, T, D)
    v_s = model.encode_actions(gather_streams(support_actions, streams, 3))  # (1, S, A, T, D)
    keys, values, key_mask = model.sigma.keys_values(m_s, v_s, support_valid)
    return DemoCache(keys * temperature, values, key_mask, streams=streams, embodiment=embodiment, task=task,
                     **rows)


class StepPolicy:
    """Closed-loop policy: ``reset()`` at episode start, then ``step(state)`` once per control step."""

    def __init__(self, model: MetaController, cache: DemoCache) -> None:
        self.model = model
        self.cache = cache
        self.window: deque[torch.Tensor] = deque(maxlen=model.config.history)

    def reset(self) -> None:
        """Forget the state history (new episode); the demo cache is kept."""
        self.window.clear()

    @torch.inference_mode()
    def step(self, state: torch.Tensor) -> torch.Tensor:
        """state (J, 3) -> per-token action (J,) for this step; 0 on unactuated tokens."""
        c, model = self.cache, self.model
        J = state.shape[0]
        x = model.embed(state.view(1, 1, 1, J, 3), c.kind, c.actuated, c.position, c.embodiment)
        z = model.structure(x, c.group, c.embodiment)  # (1, 1, 1, J, D)
        self.window.append(z.view(J, -1)[c.streams[0]])  # (A, D)
        window = torch.stack(tuple(self.window)).unsqueeze(0).unsqueeze(0)  # (1, 1, L, A, D)
        m = model.motion(window, c.task)  # (1, 1, A, L, D)
        action = model.decode(model.sigma(m, c.keys, c.values, c.key_mask))  # (1, 1, L, A)
        return action.new_zeros(J).index_copy(0, c.streams[0], action[0, 0, -1])
