"""List the task suite: every task with its embodiment, split and token count."""

import json
from dataclasses import dataclass
from typing import Annotated, Literal

import tyro


@dataclass(frozen=True)
class Args:
    action: Annotated[Literal["list"], tyro.conf.Positional] = "list"
    """What to do: `list` the tasks."""
    json: bool = False
    """Print JSON instead of a table."""
    split: Literal["all", "train", "test"] = "all"
    """Only tasks of this split."""


def run(args: Args) -> int:
    from metacontroller.model.suite import TASKS, embodiment_spec

    rows = [
        {
            "task": info.name,
            "embodiment": info.embodiment,
            "split": info.split,
            "tokens": embodiment_spec(info.embodiment).num_tokens,
        }
        for info in TASKS.values()
        if args.split in ("all", info.split)
    ]
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(f"{'task':28s} {'embodiment':14s} {'split':6s} tokens")
        for r in rows:
            print(f"{r['task']:28s} {r['embodiment']:14s} {r['split']:6s} {r['tokens']}")
    return 0
