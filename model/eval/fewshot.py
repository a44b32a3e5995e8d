"""The few-shot protocol on a suite task: fine-tune on a fixed demo subset, select on the selection
states, report on the evaluation states (three disjoint seed sets, see model/data/splits.py)."""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from metacontroller.model.data.format import Trajectory
from metacontroller.model.data.splits import load_splits
from metacontroller.model.data.store import TaskDataset
from metacontroller.model.eval.rollout import Rollouts, rollout
from metacontroller.model.eval.scores import expert_return, normalize
from metacontroller.model.nn.adapters import extract_adapter
from metacontroller.model.policy import AdapterRuntime
from metacontroller.model.suite import TASKS, embodiment_spec
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.train.finetune import FinetuneConfig, finetune
from metacontroller.model.weights import Backbone, any_task_name


def demo_ids(shots: int) -> tuple[int, ...]:
    """The fixed demo subset of a k-shot run (the committed 5- and 3-shot sets, else the first k ids)."""
    splits = load_splits()
    fixed = {len(splits.five_shot): splits.five_shot, len(splits.three_shot): splits.three_shot}
    return fixed.get(shots, tuple(range(shots)))


def demonstrations(task: str, ids: tuple[int, ...]) -> list[Trajectory]:
    dataset = TaskDataset(task)
    missing = [i for i in ids if i not in dataset.indices]
    if missing:
        raise FileNotFoundError(f"{task} lacks demonstrations {missing} (run `metacontroller datagen`)")
    return [dataset[i] for i in ids]


def task_runtime(backbone: Backbone, adapter: Adapter, task: str, demos: list[Trajectory]) -> AdapterRuntime:
    """The serving runtime of an adapter on a suite task's robot, with `demos` as its support."""
    return AdapterRuntime(backbone, adapter, embodiment_spec(TASKS[task].embodiment), demos)


def evaluate(backbone: Backbone, adapter: Adapter, task: str, demos: list[Trajectory], seeds,
             action_noise: float = 0.0, video=None) -> Rollouts:  # fmt: skip
    group = task_runtime(backbone, adapter, task, demos).new_group()  # every seed's episode at once
    return rollout(task, group, seeds, action_noise=action_noise, video=video)


def seen_task_adapter(
    backbone: Backbone, task: str, shots: int = 5, root: Path | None = None, any_task: bool = False
) -> tuple[Adapter, list[Trajectory]]:
    """A training task's own meta-trained slots as an adapter, with `shots` of its best-stage trajectories
    as support: evaluating it closed-loop measures what meta-training learned, before any fine-tuning.
    With `any_task`, the task slot is the embodiment's task-agnostic one (`--any-task` meta-training): the
    task then comes from the demos alone."""
    embodiment = TASKS[task].embodiment
    if task not in backbone.tasks or embodiment not in backbone.embodiments:
        raise KeyError(f"the backbone was not meta-trained on {task} (it knows {sorted(backbone.tasks)})")
    slot_name = any_task_name(embodiment) if any_task else task
    if slot_name not in backbone.tasks:
        raise KeyError(f"the backbone has no task-agnostic slot {slot_name} (trained without --any-task)")
    seen = backbone.embodiments[embodiment]
    dataset = TaskDataset(task, root)
    metas = dataset.metas()
    if not metas:
        raise FileNotFoundError(f"no trajectories of {task} in {dataset.folder} (`metacontroller datagen`)")
    top = max(meta.stage for meta in metas)
    ids = tuple(meta.index for meta in metas if meta.stage == top)[:shots]
    metadata = {
        "backbone_hash": backbone.hash,
        "embodiment_id": embodiment_spec(embodiment).id,
        "task": task,
        "lora_rank": backbone.config.lora_rank,
        "normalizer": seen.normalizer,
        "demo_ids": list(ids),
        "slots": f"meta-trained slots of {embodiment} and {slot_name}",
    }
    tensors = extract_adapter(backbone.model, seen.slot, backbone.tasks[slot_name])
    return Adapter(tensors=tensors, metadata=metadata), [dataset[i] for i in ids]


def mean_return(returns: Rollouts) -> float:
    return returns.mean


@dataclass(frozen=True)
class Selection:
    """Where a run's snapshots are scored and how: the initial states rolled out and the score of their
    returns. The protocol's is the selection states' mean return (`protocol_selection`); the selection audit
    (model/eval/selection_audit.py) rolls out more states and records them."""

    seeds: Sequence[int]
    score: Callable[[Rollouts], float] = mean_return


def protocol_selection() -> Selection:
    return Selection(load_splits().selection_seeds)


def finetune_on_task(
    backbone: Backbone,
    task: str,
    shots: int,
    config: FinetuneConfig,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    selection: Selection | None = None,
) -> Adapter:
    """Fine-tune on the k-shot demos; with config.select_every, keep the snapshot with the best mean return
    on the selection seeds (or the best score of `selection`)."""
    ids = demo_ids(shots)
    demos = demonstrations(task, ids)
    scored_on = selection or protocol_selection()

    def select(candidate: Adapter) -> float:
        return scored_on.score(evaluate(backbone, candidate, task, demos, scored_on.seeds))

    spec = embodiment_spec(TASKS[task].embodiment)
    adapter = finetune(backbone, spec, demos, task, config, on_event=on_event,
                       select=select if config.select_every else None)  # fmt: skip
    adapter.metadata["demo_ids"] = list(ids)
    return adapter


@dataclass(frozen=True)
class Score:
    task: str
    returns: Rollouts
    normalized_mean: float
    normalized_stderr: float
    expert: float
    random: float


def score(task: str, returns: Rollouts) -> Score:
    from metacontroller.model.eval.random_baseline import load_random_returns

    expert, random = expert_return(task), load_random_returns()[task]
    per_seed = [normalize(r, task, expert, random) for r in returns.returns]
    stderr = Rollouts(tuple(per_seed), returns.seeds).stderr
    return Score(task, returns, float(sum(per_seed) / len(per_seed)), stderr, expert, random)
