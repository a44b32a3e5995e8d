"""Few-shot fine-tuning: train only one (embodiment, task) adapter slot on a handful of demonstrations.

Everything shared is frozen. The new slot starts from the most similar robot the backbone has seen (same
token kinds; else the longest common kind prefix, with p_s^E interpolated to the new token count), found
automatically from the backbone's metadata. Support and query windows come from disjoint demonstrations.
"""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from metacontroller.model.data.episodes import Demo, EpisodeShape, sample_episodes, tokenize
from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.errors import InvalidInputError, MetaControllerError
from metacontroller.model.nn.adapters import extract_adapter, freeze_shared, model_for_new_slot
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.weights import Backbone


class FinetuneCancelled(MetaControllerError):
    """should_stop() asked the run to stop; no adapter was produced."""


@dataclass(frozen=True)
class FinetuneConfig:
    steps: int = 300
    """Optimizer steps."""
    learning_rate: float = 1e-3
    """AdamW learning rate of the adapter parameters."""
    lora_rank: int | None = None
    """Must equal the backbone's rank (slots are shaped by it); None takes the backbone's."""
    batch_size: int = 8
    """Episodes per step (before packing small robots along the joint axis)."""
    seed: int = 0
    event_every: int = 10
    """Report progress every this many steps."""
    select_every: int = 0
    """With a selector, score a snapshot every this many steps (and at the end); keep the best."""
    bf16: bool = True
    """bf16 autocast of forward and backward. On this project's CPUs (AMX) a step took 1.2 s instead of
    3.0 s, and over 50 synthetic steps the loss stayed within 0.7% of fp32's
    (``python -m metacontroller.model.nn.bench --train-precision``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.steps, int) or self.steps < 1:
            raise InvalidInputError(f"steps must be a positive integer, got {self.steps!r}")
        if not 0.0 < self.learning_rate <= 1.0:
            raise InvalidInputError(f"learning_rate must be in (0, 1], got {self.learning_rate!r}")
        if not isinstance(self.batch_size, int) or not 1 <= self.batch_size <= 256:
            raise InvalidInputError(f"batch_size must be an integer in [1, 256], got {self.batch_size!r}")


def closest_seen_embodiment(backbone: Backbone, spec: EmbodimentSpec) -> tuple[str | None, int]:
    """(name, shared kind-prefix length) of the seen embodiment whose token layout best matches `spec`."""
    kinds = tuple(int(k) for k in spec.kind_ids)
    best, best_score = None, (0, 0)
    for name, seen in backbone.embodiments.items():
        prefix = 0
        while prefix < min(len(kinds), len(seen.kinds)) and kinds[prefix] == seen.kinds[prefix]:
            prefix += 1
        score = (int(seen.kinds == kinds), prefix)
        if score > best_score:
            best, best_score = name, score
    return best, best_score[1]


def finetune(
    backbone: Backbone,
    spec: EmbodimentSpec,
    demos: Sequence[Demo],
    task: str,
    config: FinetuneConfig = FinetuneConfig(),
    on_event: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    select: Callable[[Adapter], float] | None = None,
) -> Adapter:
    """Train a new adapter. With `select` (e.g. the mean return on held-out selection states, never the
    evaluation states), snapshots are scored along the way, the best one is returned and the learning
    curve is recorded in its metadata."""
    if config.lora_rank not in (None, backbone.config.lora_rank):
        raise InvalidInputError(
            f"lora_rank {config.lora_rank} differs from the backbone's rank {backbone.config.lora_rank}"
        )
    started = time.perf_counter()
    data = tokenize(spec, demos)
    source, _ = closest_seen_embodiment(backbone, spec)
    seen = backbone.embodiments.get(source) if source else None
    source_task = next((slot for name, slot in backbone.tasks.items() if name.split("-")[0] == source), None)
    model = model_for_new_slot(
        backbone.model,
        embodiment=seen.slot if seen else None,
        task=source_task,
        source_tokens=len(seen.kinds) if seen else None,
        target_tokens=spec.num_tokens if seen else None,
    )
    model.train()
    trainable = freeze_shared(model)
    # fused: one kernel for all adapter tensors instead of a loop of small per-tensor updates.
    optimizer = torch.optim.AdamW(trainable, lr=config.learning_rate, weight_decay=0.0, fused=True)
    device_type = next(model.parameters()).device.type
    rng = np.random.default_rng(config.seed)
    shape = EpisodeShape(history=backbone.config.history)
    losses: list[float] = []
    curve: list[tuple[int, float]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None

    def snapshot(step: int) -> Adapter:
        metadata = {
            "backbone_hash": backbone.hash,
            "embodiment_id": spec.id,
            "task": task,
            "lora_rank": backbone.config.lora_rank,
            "num_tokens": spec.num_tokens,
            "normalizer": data.normalizer,
            "initialized_from": source,
            "metrics": {"steps": step, "demonstrations": len(demos)},
        }
        return Adapter(tensors=extract_adapter(model, 0, 0), metadata=metadata)

    for step in range(1, config.steps + 1):
        if should_stop is not None and should_stop():
            raise FinetuneCancelled(f"cancelled at step {step - 1} of {config.steps}")
        batch = sample_episodes([data] * config.batch_size, [0] * config.batch_size, [0] * config.batch_size,
                                shape, rng)  # fmt: skip
        with torch.autocast(device_type, dtype=torch.bfloat16, enabled=config.bf16):
            loss, _ = model(batch)  # the loss itself is computed in fp32
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(trainable, 5.0)
        optimizer.step()
        losses.append(loss.item())
        if on_event is not None and (step % config.event_every == 0 or step == config.steps):
            window = losses[-config.event_every :]
            on_event({"step": step, "total": config.steps, "loss": sum(window) / len(window)})
        if select is not None and (
            (config.select_every and step % config.select_every == 0) or step == config.steps
        ):
            score = select(snapshot(step))
            curve.append((step, score))
            if on_event is not None:
                on_event({"step": step, "total": config.steps, "selection_score": score})
            if best is None or score > best[0]:
                best = (score, step, extract_adapter(model, 0, 0))
    model.eval()
    adapter = snapshot(config.steps)
    metrics = adapter.metadata["metrics"]
    metrics["final_loss"] = float(np.mean(losses[-config.event_every :]))
    metrics["seconds"] = time.perf_counter() - started
    if best is not None:
        adapter.tensors = best[2]
        metrics.update(selected_step=best[1], selection_score=best[0], curve=curve)
    return adapter
