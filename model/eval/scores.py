"""Normalized scores: 100 * (score - random) / (expert - random), the paper's protocol."""

import numpy as np

from metacontroller.model.data.store import TaskDataset
from metacontroller.model.eval.random_baseline import load_random_returns


def expert_return(task: str) -> float:
    """Mean return of every demonstration of the task: the expert's score for normalization."""
    returns = [m.episode_return for m in TaskDataset(task, check=False).metas()]
    if not returns:
        raise FileNotFoundError(f"{task} has no demonstrations: no expert score to normalize by")
    return float(np.mean(returns))


def normalize(value: float, task: str, expert: float | None = None, random: float | None = None) -> float:
    expert = expert_return(task) if expert is None else expert
    random = load_random_returns()[task] if random is None else random
    return 100.0 * (value - random) / (expert - random)
