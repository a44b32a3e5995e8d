"""One training loop for every learner that is not meta-training: our adapter fine-tuning, FS-DT from
scratch and MetaMorph's meta-training and fine-tuning.

AdamW on the given parameters, warm-up (+ optional polynomial decay), gradient clipping, optional bf16
autocast, periodic loss events, cooperative cancellation, optional resumable checkpoints, and best-snapshot
selection with a learning curve. Meta-training (`model/train/meta.py`) has its own loop because of DDP,
packing and its metrics log.
"""

import contextlib
import logging
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from metacontroller.model.atomic import write_atomically
from metacontroller.model.errors import InvalidInputError, MetaControllerError
from metacontroller.model.nn.batch import EpisodeBatch
from metacontroller.model.train.meta import warmup_poly_decay
from metacontroller.model.train.stream import batch_stream

log = logging.getLogger(__name__)


class TrainingCancelled(MetaControllerError):
    """should_stop() asked the run to stop; nothing was produced."""


def check_anchor(strength: float) -> None:
    """Raise InvalidInputError unless `strength` is a usable `FitConfig.anchor`."""
    if not 0.0 <= strength < float("inf"):
        raise InvalidInputError(f"anchor must be a finite number >= 0, got {strength!r}")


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
    """Polynomial decay after warm-up (meta-training); fine-tuning keeps a constant rate."""
    grad_clip: float = 5.0
    select_every: int = 0
    """With a selector, score a snapshot every this many steps (and at the end); keep the best."""
    seed: int = 0
    event_every: int = 10
    """Report the mean loss every this many steps."""
    checkpoint_every: int = 0
    """With a checkpoint path, save model + optimizer every this many steps (and at the end)."""
    bf16: bool = False
    """bf16 autocast of forward and backward (the loss itself is computed in fp32)."""
    dropout: bool = True
    """Train in train mode (dropout, drop-path); False: in eval mode, the deterministic network served."""
    ema: float = 0.0
    """Decay per step of an exponential moving average of the trained parameters (0: off). Selection
    scores the average and the run ends holding it. Measured on our fine-tuning (0.995, backbone v5, same
    training runs): open-loop error 3-7% lower, closed-loop hopper hop 20.9 -> 22.0, stand 45.5 -> 39.9;
    the selection scores of nearby snapshots still jumped (hop: 35, 34, 64, 4 at steps 300 ... 1,200)."""
    anchor: float = 0.0
    """Strength of a pull of the trained parameters toward where they started (L2-SP): each step minimizes
    the loss + anchor * sum((p - p_start)^2), and reports the loss alone (0: off). On our wolf walk adapter
    (backbone v12, seed 0) 1e-4 and 1e-3 raised the open-loop error on unseen trajectories 0.115 -> 0.122
    / 0.154 and scored -1.7 / 7.9 (3.8 without): off by default (results/README.md)."""
    max_minutes: float = 0.0
    """Stop after this many minutes (a normal end: checkpointed, selected, reported); 0: no limit."""
    loader_workers: int = 0
    """Processes that sample batches ahead of the step (`stream.batch_stream`; 0: sample in the loop)."""
    device: str = "cpu"

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "event_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{name} must be a positive integer, got {value!r}")
        if not 0.0 < self.learning_rate <= 1.0:
            raise InvalidInputError(f"learning_rate must be in (0, 1], got {self.learning_rate!r}")
        if not 0.0 <= self.ema < 1.0:
            raise InvalidInputError(f"ema must be in [0, 1), got {self.ema!r}")
        check_anchor(self.anchor)
        if self.loader_workers < 0:
            raise InvalidInputError(f"loader_workers must be >= 0, got {self.loader_workers}")

    def rate(self, step: int) -> float:
        """Learning rate of (0-based) `step`: the schedule of our meta-training (model/train/meta.py)."""
        if step >= self.warmup and not self.decay:
            return self.learning_rate
        return warmup_poly_decay(step, self.learning_rate, self.warmup, self.steps, 0.9)

    def ema_decay(self, step: int) -> float:
        """Decay of the average after (1-based) `step`: short at first, so that early steps fade fast."""
        return min(self.ema, (1 + step) / (10 + step))


@torch.no_grad()
def _assign(parameters: list[nn.Parameter], values: list[torch.Tensor]) -> None:
    for p, value in zip(parameters, values, strict=True):
        p.copy_(value)


class _Average:
    """An exponential moving average of some parameters, and a context that swaps it into them."""

    def __init__(self, parameters: list[nn.Parameter]) -> None:
        self.parameters = parameters
        self.values = [p.detach().clone() for p in parameters]

    @torch.no_grad()
    def update(self, decay: float) -> None:
        torch._foreach_lerp_(self.values, [p.detach() for p in self.parameters], 1.0 - decay)

    @contextlib.contextmanager
    def swapped_in(self) -> Iterator[None]:
        current = [p.detach().clone() for p in self.parameters]
        _assign(self.parameters, self.values)
        try:
            yield
        finally:
            _assign(self.parameters, current)


def fit(
    model: nn.Module,
    parameters: Iterable[nn.Parameter],
    sample: Callable[[np.random.Generator], EpisodeBatch],
    loss: Callable[[EpisodeBatch], torch.Tensor],
    config: FitConfig,
    select: Callable[[], float] | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    checkpoint: Path | None = None,
) -> dict[str, Any]:
    """Train the `parameters` of `model` that require grad on sampled batches; return metrics. The model
    ends on the CPU in eval mode, holding the best snapshot under `select` (if given) or the last one
    (snapshots are of the parameters' moving average when `config.ema` is set).

    `select` scores the model as it is (e.g. the mean return on the selection states, never the evaluation
    states). `should_stop` is polled before every step; True raises TrainingCancelled. With `checkpoint`,
    a run resumes from it (model, optimizer, step) and saves it as it goes.
    """
    started = time.perf_counter()
    device = torch.device(config.device)
    model.to(device).train(config.dropout)
    trainable = [p for p in parameters if p.requires_grad]
    # fused: one kernel for all tensors instead of a loop of small per-tensor updates (adapters are many).
    optimizer = torch.optim.AdamW(trainable, lr=config.learning_rate, weight_decay=0.0, fused=True)
    step = 0
    average = _Average(trainable) if config.ema else None
    start = [p.detach().clone() for p in trainable] if config.anchor else []
    if checkpoint is not None and checkpoint.exists():
        state = torch.load(checkpoint, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step = int(state["step"])
        if average is not None:
            average.values = [v.to(device) for v in state.get("average", average.values)]
        start = [v.to(device) for v in state.get("start", start)]
        log.info("resumed %s at step %d", checkpoint, step)
    # A resumed run continues with fresh but reproducible batches: the seed mixes in the step.
    batches = batch_stream(sample, [config.seed, step], config.loader_workers)
    # Dropout draws from torch's global generator: seeded here, a run no longer depends on what ran before it
    # in the process (two table cells with identical settings, one after other cells, scored 45.7 and 62.7).
    torch.manual_seed(config.seed * 1_000_003 + step)
    losses: list[float] = []
    curve: list[tuple[int, float]] = []
    best: tuple[float, int, list[torch.Tensor]] | None = None
    deadline = started + config.max_minutes * 60 if config.max_minutes else float("inf")
    while step < config.steps:
        if should_stop is not None and should_stop():
            raise TrainingCancelled(f"cancelled at step {step} of {config.steps}")
        for group in optimizer.param_groups:
            group["lr"] = config.rate(step)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
            value = loss(next(batches).to(device))
        objective = value
        if start:
            drift = sum(((p - p0) ** 2).sum() for p, p0 in zip(trainable, start, strict=True))
            objective = value + config.anchor * drift
        optimizer.zero_grad(set_to_none=True)
        objective.backward()
        torch.nn.utils.clip_grad_norm_(trainable, config.grad_clip)
        optimizer.step()
        step += 1
        if average is not None:
            average.update(config.ema_decay(step))
        losses.append(value.item())
        last = step == config.steps or time.perf_counter() > deadline
        if on_event is not None and (step % config.event_every == 0 or last):
            window = losses[-config.event_every:]
            on_event({"step": step, "total": config.steps, "loss": sum(window) / len(window)})
        if checkpoint is not None and ((config.checkpoint_every and step % config.checkpoint_every == 0)
                                       or last):
            state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step}
            if average is not None:
                state["average"] = average.values
            if start:
                state["start"] = start
            write_atomically(checkpoint, lambda tmp, state=state: torch.save(state, tmp))
        if select is not None and ((config.select_every and step % config.select_every == 0) or last):
            with average.swapped_in() if average is not None else contextlib.nullcontext():
                model.cpu().eval()
                score = select()
                if best is None or score > best[0]:
                    # Only the trained tensors change: keep those, not a copy of the whole (frozen) model.
                    best = (score, step, [p.detach().cpu().clone() for p in trainable])
            model.to(device).train(config.dropout)
            curve.append((step, score))
            if on_event is not None:
                on_event({"step": step, "total": config.steps, "selection_score": score})
        if last:
            break
    batches.close()  # stops the workers, if any
    model.cpu().eval()
    if average is not None and best is None:
        _assign(trainable, average.values)
    metrics: dict[str, Any] = {"steps": step, "seconds": time.perf_counter() - started}
    if losses:
        metrics["final_loss"] = float(np.mean(losses[-config.event_every:]))
    if best is not None:
        _assign(trainable, best[2])
        metrics.update(selected_step=best[1], selection_score=best[0], curve=curve)
    return metrics
