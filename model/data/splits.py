"""Fixed seeds of the few-shot protocol, committed in `datasets/splits.json`.

Every trajectory's initial state is `TaskEnv.reset(seed)`. Demonstration `i` of a task uses seed `i`
(DEMO_SEEDS); held-out tasks are evaluated on 20 fixed seeds and checkpoints are selected on 10 others,
all disjoint from each other, from demonstration seeds and from the random baseline's (1,000,000 up), so
selection never sees the reported initial states.
"""

import json
from dataclasses import dataclass
from pathlib import Path

from metacontroller.model.data.store import datasets_root

DEMO_SEEDS = range(0, 100_000)
EVAL_SEED_BASE = 100_000
SELECTION_SEED_BASE = 200_000
SPLITS_FILE = "splits.json"


@dataclass(frozen=True)
class Splits:
    eval_seeds: tuple[int, ...]
    """20 initial states every reported few-shot score is measured on."""
    selection_seeds: tuple[int, ...]
    """10 initial states for checkpoint / rank selection."""
    five_shot: tuple[int, ...]
    """Trajectory ids of the 5-shot demonstration set of every held-out task."""
    three_shot: tuple[int, ...]
    """Trajectory ids of the 3-shot set (a subset of the 5-shot set)."""
    min_demos: int
    """Demonstrations each held-out task must have."""


def default_splits() -> Splits:
    return Splits(
        eval_seeds=tuple(range(EVAL_SEED_BASE, EVAL_SEED_BASE + 20)),
        selection_seeds=tuple(range(SELECTION_SEED_BASE, SELECTION_SEED_BASE + 10)),
        five_shot=(0, 1, 2, 3, 4),
        three_shot=(0, 1, 2),
        min_demos=15,
    )


def load_splits(root: Path | None = None) -> Splits:
    """The committed splits (`datasets/splits.json`)."""
    raw = json.loads(((root or datasets_root()) / SPLITS_FILE).read_text())
    return Splits(
        eval_seeds=tuple(raw["eval_seeds"]),
        selection_seeds=tuple(raw["selection_seeds"]),
        five_shot=tuple(raw["five_shot"]),
        three_shot=tuple(raw["three_shot"]),
        min_demos=int(raw["min_demos"]),
    )


def write_splits(splits: Splits, root: Path | None = None) -> Path:
    path = (root or datasets_root()) / SPLITS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(splits.__dict__, indent=1) + "\n")
    return path
