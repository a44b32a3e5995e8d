"""What the baselines share: a token-space controller, the masked behaviour-cloning loss and one trainer.

Both baselines learn from the same `EpisodeBatch`es as the Meta-Controller (`sample_episodes`), so data,
batch size and step counts line up with ours. They have no support set, so they ignore the support/query
split and regress the actions of every window of a row.
"""

import copy
import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from metacontroller.model.atomic import write_atomically
from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.nn.batch import EpisodeBatch
from metacontroller.model.train.meta import warmup_poly_decay

log = logging.getLogger(__name__)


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


@dataclass(frozen=True)
class FitConfig:
    steps: int = 300
    """Optimizer steps (our fine-tuning's default: 300)."""
    batch_size: int = 8
    """Rows per step (as our fine-tuning: each row holds support + query windows of the task)."""
    learning_rate: float = 1e-3
    warmup: int = 0
    """Linear warm-up steps (0: none)."""
    decay: bool = False
    """Polynomial decay after warm-up (meta-training); fine-tuning keeps a constant rate like ours."""
    grad_clip: float = 5.0
    select_every: int = 0
    """With a selector, score a snapshot every this many steps (and at the end); keep the best."""
    seed: int = 0
    event_every: int = 10
    """Report the mean loss every this many steps."""
    checkpoint_every: int = 0
    """With a checkpoint path, save model + optimizer every this many steps (and at the end)."""
    device: str = "cpu"

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "event_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"FitConfig.{name} must be a positive integer, got {value!r}")
        if not 0.0 < self.learning_rate <= 1.0:
            raise InvalidInputError(f"FitConfig.learning_rate must be in (0, 1], got {self.learning_rate!r}")

    def rate(self, step: int) -> float:
        """Learning rate of (0-based) `step`: the schedule of our meta-training (model/train/meta.py)."""
        if step >= self.warmup and not self.decay:
            return self.learning_rate
        return warmup_poly_decay(step, self.learning_rate, self.warmup, self.steps, 0.9)


def fit(
    model: nn.Module,
    parameters: Iterable[nn.Parameter],
    sample: Callable[[np.random.Generator], EpisodeBatch],
    loss: Callable[[EpisodeBatch], torch.Tensor],
    config: FitConfig,
    select: Callable[[], float] | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    checkpoint: Path | None = None,
) -> dict[str, Any]:
    """Train `parameters` of `model` on sampled batches; return metrics. The model ends on the CPU in eval
    mode, holding the best snapshot under `select` (if given) or the last one.

    With `checkpoint`, a run resumes from it (model, optimizer, step) and saves it as it goes.
    """
    started = time.perf_counter()
    device = torch.device(config.device)
    model.to(device).train()
    trainable = [p for p in parameters if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=config.learning_rate, weight_decay=0.0)
    step = 0
    if checkpoint is not None and checkpoint.exists():
        state = torch.load(checkpoint, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step = int(state["step"])
        log.info("resumed %s at step %d", checkpoint, step)
    # A resumed run continues with fresh but reproducible batches: the seed mixes in the step.
    rng = np.random.default_rng([config.seed, step])
    losses: list[float] = []
    curve: list[tuple[int, float]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    while step < config.steps:
        for group in optimizer.param_groups:
            group["lr"] = config.rate(step)
        value = loss(sample(rng).to(device))
        optimizer.zero_grad(set_to_none=True)
        value.backward()
        torch.nn.utils.clip_grad_norm_(trainable, config.grad_clip)
        optimizer.step()
        step += 1
        losses.append(value.item())
        last = step == config.steps
        if on_event is not None and (step % config.event_every == 0 or last):
            window = losses[-config.event_every:]
            on_event({"step": step, "total": config.steps, "loss": sum(window) / len(window)})
        if checkpoint is not None and ((config.checkpoint_every and step % config.checkpoint_every == 0)
                                       or last):
            state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step}
            write_atomically(checkpoint, lambda tmp, state=state: torch.save(state, tmp))
        if select is not None and ((config.select_every and step % config.select_every == 0) or last):
            model.cpu().eval()
            score = select()
            model.to(device).train()
            curve.append((step, score))
            if on_event is not None:
                on_event({"step": step, "total": config.steps, "selection_score": score})
            if best is None or score > best[0]:
                best = (score, step, copy.deepcopy(model.state_dict()))
    model.cpu().eval()
    metrics: dict[str, Any] = {"steps": step, "seconds": time.perf_counter() - started}
    if losses:
        metrics["final_loss"] = float(np.mean(losses[-config.event_every:]))
    if best is not None:
        model.load_state_dict(best[2])
        metrics.update(selected_step=best[1], selection_score=best[0], curve=curve)
    return metrics
