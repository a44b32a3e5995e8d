"""Few-shot fine-tuning: train only one (embodiment, task) adapter slot on a handful of demonstrations.

Everything shared is frozen. The new slots start as copies of a seen (embodiment, task) pair, found
automatically: among the seen robots with the closest token layout (same token kinds; else the longest
common kind prefix, with p_s^E interpolated to the new token count), the task whose slots best predict the
demos' actions. A new task of a seen robot (the same compiled MJCF) keeps that robot's meta-trained
embodiment slot and normalizer, and trains the task slot alone. Support and query windows come from
disjoint demonstrations.

A step is one row: `batch_size` query windows all matched against one shared set of support windows, the
row exactly as wide as the robot's tokens. The same query windows in 8 rows of 4 support + 4 query windows
(meta-training's episodes) cost 1.8x the time per step at the same loss per step (hopper-stand, bf16, one
thread: 449 -> 250 ms), since f_s and f_m run over 4 support windows per step instead of 32.
"""

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from metacontroller.model.data.episodes import (
    Demo,
    EpisodeShape,
    check_state_noise,
    perturb_states,
    sample_episodes,
    tokenize,
)
from metacontroller.model.embodiment import EmbodimentSpec, Normalizer
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.nn.adapters import extract_adapter, freeze_shared, model_for_new_slot
from metacontroller.model.nn.batch import EpisodeBatch
from metacontroller.model.nn.inference import is_positive_number
from metacontroller.model.nn.model import MetaController
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.train.loop import FitConfig, check_anchor, fit
from metacontroller.model.weights import Backbone


def native_bf16() -> bool:
    """Whether this CPU computes bf16 in hardware (AMX or AVX512-BF16). Elsewhere autocast emulates it: on
    an AVX2-only EPYC a wolf fine-tuning step took 11.5 s in bf16 and 1.3 s in fp32."""
    return torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()


@dataclass(frozen=True)
class FinetuneConfig:
    steps: int = 1200
    """Optimizer steps. 300 underfit 5 demos badly: on the hopper tasks 1,200 steps scored 2-3.5x higher for
    every method (README, few-shot budget). A table cell (selection every 300, then evaluation) took ~9
    minutes of one CPU thread here beside other jobs."""
    learning_rate: float = 1e-3
    """AdamW learning rate of the adapter parameters."""
    lora_rank: int | None = None
    """Rank of the adapter's LoRA factors (None: the backbone's; the paper searched 4, 8 and 16). Another
    rank starts from the copied slots' factors resized (`resized_lora`: the same update when higher, its best
    approximation when lower, which also holds for a seen robot's frozen embodiment slot); serving folds
    the factors into dense weights, so the rank costs nothing per step."""
    batch_size: int = 32
    """Query windows per step (matched against one shared set of `support_windows` support windows)."""
    support_windows: int = 4
    """Support windows per step, shared by all its query windows (meta-training's episodes hold 4)."""
    seed: int = 0
    event_every: int = 10
    """Report progress every this many steps."""
    select_every: int = 0
    """With a selector, score a snapshot every this many steps (and at the end); keep the best."""
    bf16: bool = field(default_factory=native_bf16)
    """bf16 autocast of forward and backward; by default where the CPU computes bf16 natively. On the
    project's AMX CPUs a step took 1.2 s instead of 3.0 s, and over 50 synthetic steps the loss stayed
    within 0.7% of fp32's (``python -m metacontroller.model.nn.bench --train-precision``)."""
    ema: float = 0.0
    """Decay of a moving average of the adapter's parameters, which selection scores and the adapter
    holds (0: off; `FitConfig.ema`)."""
    state_noise: float = 0.0
    """Std of Gaussian noise on the query windows' normalized states, the actions kept (0: off;
    `perturb_states`). Three training seeds on backbone v6 (results/README.md): 0.02 and 0.05 raised
    hopper hop 25 -> 38 and stand 27 -> 36 / 47 but lowered hop-backwards and reacher-four easy; the
    five-task average moved 29.1 -> 30.7 / 30.8, so it stays off."""
    anchor: float = 0.0
    """Pull of the adapter's parameters toward the slots it started from (`FitConfig.anchor`; 0: off)."""
    temperatures: tuple[float, ...] = (1.0,)
    """sigma's attention temperature at serving (`prepare`). Snapshots are selected at the first; with
    several, the kept snapshot is scored at each and keeps the best (which needs a selector). Choosing among
    1, 1.5, 2 and 3 so raised wolf walk over three adapters from 5.3 to 11.9 and moved six other held-out
    tasks within their seeds' spread (+0.9 on the seven; results/README.md, thirty-fourth session)."""
    action_gains: tuple[float, ...] = (1.0,)
    """Factors on the action head's output before its tanh at serving (the adapter's `action_gain`); with
    several, chosen like `temperatures`, after them. A regression's actions shrink toward the demos' mean
    where it is unsure, and the wolf's SAC demos are bang-bang (27% of their actions beyond 0.95, ours' 0-12%
    in closed loop). Choosing among 1, 1.5, 2 and 3 raised wolf walk over three seeds from 9.0 (the same
    adapters at 1) to 30.6, lowered wolf run from 15.7 to 13.8 and kept 1 on the tasks a gain hurts
    (results/README.md, thirty-eighth session)."""
    dropout: bool = False
    """Dropout and drop-path in the frozen backbone while the adapter trains. Off, the adapter fits the
    network that serving runs: the final loss fell 1.5-3.3x on all 8 held-out tasks (hopper-stand, 1,200
    steps: 0.0158 -> 0.0085, to FS-DT's level) and selection kept improving to the last step (README)."""

    def __post_init__(self) -> None:
        if not isinstance(self.steps, int) or self.steps < 1:
            raise InvalidInputError(f"steps must be a positive integer, got {self.steps!r}")
        if not 0.0 < self.learning_rate <= 1.0:
            raise InvalidInputError(f"learning_rate must be in (0, 1], got {self.learning_rate!r}")
        check_state_noise(self.state_noise)
        rank = self.lora_rank
        if rank is not None and (not isinstance(rank, int) or isinstance(rank, bool) or rank < 1):
            raise InvalidInputError(f"lora_rank must be a positive integer, got {rank!r}")
        check_factors("temperatures", self.temperatures)
        check_factors("action_gains", self.action_gains)
        check_anchor(self.anchor)
        for name in ("batch_size", "support_windows"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= 256:
                raise InvalidInputError(f"{name} must be an integer in [1, 256], got {value!r}")


def check_factors(name: str, factors: tuple[float, ...]) -> None:
    """Serving factors to choose among (`temperatures`, `action_gains`): distinct positive numbers."""
    positive = all(is_positive_number(f) for f in factors)
    if not (factors and positive and len(set(factors)) == len(factors)):
        raise InvalidInputError(f"{name} must be distinct positive numbers: {factors!r}")


def _choose_factor(adapter: Adapter, key: str, factors: tuple[float, ...],
                   select: Callable[[Adapter], float]) -> dict[str, float]:
    """Set the adapter's serving factor `key` to the first of `factors` that scores best; their scores."""
    scores = {}
    for factor in factors:
        adapter.metadata[key] = factor
        scores[factor] = select(adapter)
    adapter.metadata[key] = max(scores, key=scores.__getitem__)
    return {str(f): score for f, score in scores.items()}


def closest_seen_embodiments(backbone: Backbone, spec: EmbodimentSpec) -> list[str]:
    """The seen embodiments whose token layout best matches `spec`: the same token kinds, else the longest
    common kind prefix (ties all kept; none when no seen robot shares even the first kind)."""
    kinds = tuple(int(k) for k in spec.kind_ids)
    best: list[str] = []
    best_score = (0, 0)
    for name, seen in backbone.embodiments.items():
        prefix = 0
        while prefix < min(len(kinds), len(seen.kinds)) and kinds[prefix] == seen.kinds[prefix]:
            prefix += 1
        score = (int(seen.kinds == kinds), prefix)
        if score > best_score:
            best, best_score = [name], score
        elif score == best_score and score > (0, 0):
            best.append(name)
    return best


def seen_embodiment(backbone: Backbone, spec: EmbodimentSpec) -> str | None:
    """The seen robot that `spec` is (the same `EmbodimentSpec.id`, i.e. the same compiled MJCF), if any."""
    return next((name for name, seen in backbone.embodiments.items() if seen.id == spec.id), None)


@torch.no_grad()
def _demo_loss(model: MetaController, batches: Sequence[EpisodeBatch]) -> float:
    device = next(model.parameters()).device
    model.eval()
    return float(np.mean([model(batch.to(device)).item() for batch in batches]))


def starting_model(
    backbone: Backbone, spec: EmbodimentSpec, batches: Sequence[EpisodeBatch], robots: Sequence[str],
    rank: int | None = None,
) -> tuple[MetaController, str | None, dict[str, float]]:
    """The one-slot model fine-tuning starts from (LoRA of `rank`, None: the backbone's), the
    "embodiment/task" whose slots it copies, and the loss on `batches` (windows of the demos) of every
    candidate.

    Candidates are the tasks of the seen `robots` (the robot `spec` is, if seen, else those with the
    closest token layout); the one whose slots best predict the demos' actions wins. So a new task of a seen
    robot (walker walk-backwards) starts from its most similar seen task, and a new robot from the task of a
    similar robot that fits it best. With no similar robot, the slots start fresh."""
    best: tuple[float, MetaController | None, str | None] = (float("inf"), None, None)
    losses: dict[str, float] = {}
    for name in robots:
        seen = backbone.embodiments[name]
        for task in [task for task in backbone.tasks if task.split("-")[0] == name] or [None]:
            model = model_for_new_slot(
                backbone.model, embodiment=seen.slot, task=backbone.tasks[task] if task else None,
                source_tokens=len(seen.kinds), target_tokens=spec.num_tokens, rank=rank)  # fmt: skip
            key = f"{name}/{task}"
            losses[key] = _demo_loss(model, batches)
            if losses[key] < best[0]:
                best = (losses[key], model, key)
    _, model, source = best
    return (model or model_for_new_slot(backbone.model, rank=rank)).train(), source, losses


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
    if max(len(config.temperatures), len(config.action_gains)) > 1 and select is None:
        raise InvalidInputError("several matching temperatures or action gains need a selector to choose "
                                "among them")
    rank = backbone.config.lora_rank if config.lora_rank is None else config.lora_rank
    if rank > backbone.config.hidden:
        raise InvalidInputError(f"lora_rank must be at most the backbone's hidden size "
                                f"{backbone.config.hidden}, got {rank}")  # fmt: skip
    started = time.perf_counter()
    # A seen robot keeps what meta-training learned of it, its tokens' normalizer and its embodiment slot:
    # on walker walk-backwards that took every one of three runs above every run that refitted and retrained
    # them (results/README.md, thirty-first session).
    seen = seen_embodiment(backbone, spec)
    normalizer = backbone.embodiments[seen].normalizer if seen else None
    data = tokenize(spec, demos, Normalizer.from_dict(normalizer) if normalizer else None)
    shape = EpisodeShape(support=config.support_windows, query=config.batch_size,
                         history=backbone.config.history, pack_tokens=spec.num_tokens)  # fmt: skip

    def sample(rng: np.random.Generator) -> EpisodeBatch:
        return perturb_states(sample_episodes([data], [0], [0], shape, rng), config.state_noise, rng)

    torch.manual_seed(config.seed)  # fresh slots are drawn from torch's global generator
    probe = np.random.default_rng(config.seed + 1)  # fixed windows: every candidate sees the same ones
    robots = [seen] if seen else closest_seen_embodiments(backbone, spec)
    batches = [sample(probe) for _ in range(2)]
    model, source, candidate_losses = starting_model(backbone, spec, batches, robots, rank)
    trainable = freeze_shared(model, embodiment=seen is None)

    def snapshot() -> Adapter:
        metadata = {
            "backbone_hash": backbone.hash,
            "embodiment_id": spec.id,
            "task": task,
            "lora_rank": rank,
            "num_tokens": spec.num_tokens,
            "normalizer": data.normalizer,
            "initialized_from": source,
            "seen_embodiment": seen,
            "matching_temperature": config.temperatures[0],
            "action_gain": config.action_gains[0],
            # runs differ between a CPU that autocasts to bf16 and one that trains in fp32 (`native_bf16`)
            "metrics": {"demonstrations": len(demos), "initial_losses": candidate_losses,
                        "precision": "bf16" if config.bf16 else "fp32"},
        }
        return Adapter(tensors=extract_adapter(model, 0, 0), metadata=metadata)

    fit_config = FitConfig(steps=config.steps, batch_size=1, learning_rate=config.learning_rate,
                           select_every=config.select_every, seed=config.seed, event_every=config.event_every,
                           bf16=config.bf16, dropout=config.dropout, ema=config.ema,
                           anchor=config.anchor)  # fmt: skip
    metrics = fit(model, trainable, sample, model, fit_config,
                  select=(lambda: select(snapshot())) if select else None, on_event=on_event,
                  should_stop=should_stop)  # fmt: skip
    adapter = snapshot()  # the model now holds the selected (or the last) snapshot
    if select is not None:  # several factors without a selector are refused above
        for key, factors, scores_key in (("matching_temperature", config.temperatures, "temperature_scores"),
                                         ("action_gain", config.action_gains, "action_gain_scores")):
            if len(factors) > 1:
                metrics[scores_key] = _choose_factor(adapter, key, factors, select)
    adapter.metadata["metrics"].update(metrics)
    adapter.metadata["metrics"]["seconds"] = time.perf_counter() - started
    return adapter
