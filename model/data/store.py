"""Datasets on disk: `datasets/<task>/<index:05d>.npz`, one file per trajectory.

One file per trajectory means regenerating a task never rewrites another, generation resumes per
trajectory, and loading is lazy: a `TaskDataset` lists files and reads each only when asked.
"""

import os
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path

from metacontroller.model.data.format import Trajectory, TrajectoryMeta, load, read_meta
from metacontroller.model.data.validate import validate
from metacontroller.model.embodiment.spec import EmbodimentSpec
from metacontroller.model.errors import InvalidDataError

DATASETS_ENV = "METACONTROLLER_DATASETS"
SUFFIX = ".npz"


def datasets_root() -> Path:
    """`$METACONTROLLER_DATASETS`, else the repository's top-level `datasets/`."""
    return Path(os.environ.get(DATASETS_ENV) or Path(__file__).resolve().parents[2] / "datasets")


def trajectory_path(root: Path, task: str, index: int) -> Path:
    return root / task / f"{index:05d}{SUFFIX}"


def _suite_robot(task: str) -> str:
    from metacontroller.model.suite import TASKS  # dm_control: without it, pass a spec

    if task not in TASKS:
        raise KeyError(f"unknown task {task!r}")
    return TASKS[task].embodiment


class TaskDataset:
    """The trajectories of one task, read lazily; `check=True` validates each on reading against `spec`
    (default: the suite's robot of the task)."""

    def __init__(
        self, task: str, root: Path | None = None, check: bool = True, spec: EmbodimentSpec | None = None
    ) -> None:
        self.task = task
        self._robot = spec.name if spec else _suite_robot(task)  # an unknown task fails here, not on reading
        self._spec = spec
        self.folder = (root or datasets_root()) / task
        self.check = check

    @cached_property
    def spec(self) -> EmbodimentSpec:
        # Compiled on first use: reading metadata or unchecked trajectories never needs the robot.
        if self._spec is not None:
            return self._spec
        from metacontroller.model.suite import embodiment_spec

        return embodiment_spec(self._robot)

    @cached_property
    def indices(self) -> list[int]:
        if not self.folder.is_dir():
            return []
        out = []
        for path in self.folder.glob(f"*{SUFFIX}"):
            if not path.stem.isdigit():
                raise InvalidDataError(f"{path}: trajectory files are named <index>{SUFFIX}")
            out.append(int(path.stem))
        return sorted(out)

    def __len__(self) -> int:
        return len(self.indices)

    def path(self, index: int) -> Path:
        return trajectory_path(self.folder.parent, self.task, index)

    def __getitem__(self, index: int) -> Trajectory:
        """Trajectory with id `index` (ids, not positions: a dataset may have gaps)."""
        path = self.path(index)
        if not path.exists():
            raise KeyError(f"{self.task} has no trajectory {index} ({path})")
        trajectory = load(path)
        if self.check:
            validate(trajectory, self.spec, self.task, source=str(path))
        if trajectory.meta.index != index:
            found = trajectory.meta.index
            raise InvalidDataError(f"{path}: metadata index {found} does not match the file name")
        return trajectory

    def __iter__(self) -> Iterator[Trajectory]:
        return (self[i] for i in self.indices)

    def metas(self) -> list[TrajectoryMeta]:
        return [read_meta(self.path(i)) for i in self.indices]
