"""Returns of a uniform random policy: the zero of every normalized score.

Each task gets RANDOM_EPISODES episodes from seeds RANDOM_SEED_BASE + i; the action sequence is seeded too,
so the table is exactly reproducible. Results live in `model/eval/random_returns.json`.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from metacontroller.model.suite import TASKS, TaskEnv

RANDOM_EPISODES = 20
RANDOM_SEED_BASE = 1_000_000
"""Seeds of the random-baseline initial states (disjoint from datasets' seed ranges)."""
RANDOM_RETURNS_FILE = Path(__file__).parent / "random_returns.json"


@dataclass(frozen=True)
class RandomScore:
    mean: float
    stderr: float
    returns: tuple[float, ...]


def random_returns(task: str, episodes: int = RANDOM_EPISODES) -> RandomScore:
    env = TaskEnv(task)
    low, high = env.action_bounds()
    returns = []
    for i in range(episodes):
        actions = np.random.default_rng(RANDOM_SEED_BASE + i)
        env.reset(seed=RANDOM_SEED_BASE + i)
        total = 0.0
        while not env.done:
            total += env.step(actions.uniform(low, high))[1]
        returns.append(total)
    values = np.array(returns)
    stderr = float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0
    return RandomScore(mean=float(values.mean()), stderr=stderr, returns=tuple(returns))


def load_random_returns() -> dict[str, float]:
    """task -> mean random return, from the committed table."""
    table = json.loads(RANDOM_RETURNS_FILE.read_text())
    return {task: entry["mean"] for task, entry in table.items()}


def write_random_returns(tasks: list[str] | None = None, episodes: int = RANDOM_EPISODES) -> dict:
    table = json.loads(RANDOM_RETURNS_FILE.read_text()) if RANDOM_RETURNS_FILE.exists() else {}
    for task in tasks or list(TASKS):
        score = random_returns(task, episodes)
        table[task] = {"mean": score.mean, "stderr": score.stderr, "episodes": episodes}
    tmp = RANDOM_RETURNS_FILE.with_suffix(".tmp")
    tmp.write_text(json.dumps(dict(sorted(table.items())), indent=1) + "\n")
    tmp.replace(RANDOM_RETURNS_FILE)
    return table
