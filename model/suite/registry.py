"""One registry of embodiments and tasks: `TASKS["walker-walk"]`, `EMBODIMENTS["walker"]`.

Family modules register themselves on import (see `metacontroller.model.suite.__init__`). A task name is
`EMBODIMENT-TASK`; its split says whether it is meta-training data or held out for few-shot evaluation.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np
from dm_control.rl import control

from metacontroller.model.embodiment.spec import EmbodimentSpec

Split = Literal["train", "test"]

ExtrasFn = Callable[[object], np.ndarray]
"""physics -> the task's extras vector (observations that belong to no joint)."""


@dataclass(frozen=True)
class Embodiment:
    name: str
    model: Callable[[], tuple[bytes | str, Mapping[str, bytes]]]
    """Returns (MJCF, assets) of the robot."""
    extras_dim: int = 0
    extras: ExtrasFn | None = None


@dataclass(frozen=True)
class TaskInfo:
    name: str
    embodiment: str
    task: str
    split: Split
    make: Callable[[np.random.RandomState], control.Environment]
    """Builds the dm_control environment (one control step = one environment step)."""


EMBODIMENTS: dict[str, Embodiment] = {}
TASKS: dict[str, TaskInfo] = {}


def register_embodiment(embodiment: Embodiment) -> Embodiment:
    if embodiment.name in EMBODIMENTS:
        raise ValueError(f"embodiment {embodiment.name!r} is registered twice")
    EMBODIMENTS[embodiment.name] = embodiment
    return embodiment


def register_task(embodiment: str, task: str, split: Split = "train"):
    """Decorator: register `make(random) -> control.Environment` as task `embodiment-task`."""

    def decorate(make: Callable[[np.random.RandomState], control.Environment]):
        name = f"{embodiment}-{task}"
        if name in TASKS:
            raise ValueError(f"task {name!r} is registered twice")
        TASKS[name] = TaskInfo(name=name, embodiment=embodiment, task=task, split=split, make=make)
        return make

    return decorate


@cache
def embodiment_spec(name: str) -> EmbodimentSpec:
    """The EmbodimentSpec of a suite robot, derived from its MJCF like any uploaded robot's."""
    embodiment = EMBODIMENTS[name]
    xml, assets = embodiment.model()
    return EmbodimentSpec.from_mjcf(xml, name=name, extras_dim=embodiment.extras_dim, assets=assets)
