"""Open-loop (teacher-forced) action error: a policy fed an expert trajectory's states step by step, as
the server runs it, against the actions the expert took there.

It separates the two ways imitation fails closed-loop: a large error means the policy has not learned
the demonstrations; a small error with a low return means small errors compound once the policy's own
actions lead it off the expert's states. The same comparison with the support's actions negated tells
whether the policy imitates its demonstrations at all: one that reads the actions from its support follows
the negated ones, one that has memorized the task does not change.
"""

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from metacontroller.model.data.episodes import Demo
from metacontroller.model.data.format import Trajectory
from metacontroller.model.data.store import TaskDataset
from metacontroller.model.eval.rollout import LockstepController
from metacontroller.model.suite.environment import Observation


@dataclass(frozen=True)
class OpenLoopError:
    steps: int
    """Steps compared, over all trajectories."""
    mse: float
    """Mean over steps and actuators of (policy - expert)^2, in control units."""
    zero_mse: float
    """The same for a policy that always outputs 0 (the scale to read `mse` against)."""
    correlation: float
    """Pearson correlation of the policy's and the expert's controls."""


def open_loop_error(controller: LockstepController, trajectories: Sequence[Demo],
                    steps: int = 0) -> OpenLoopError:
    """Any method's controller (ours' `PolicyGroup`, a baseline's), fed all trajectories side by side, one
    new episode each. `steps` > 0 compares only each trajectory's first steps."""
    if not trajectories:
        raise ValueError("open-loop error needs at least one trajectory")
    lengths = [min(steps, len(t.action)) if steps else len(t.action) for t in trajectories]
    predicted: list[list[np.ndarray]] = [[] for _ in trajectories]
    controller.start(len(trajectories))
    for t in range(max(lengths)):
        # A trajectory that has ended repeats its last state; those steps' actions are not compared.
        at = [min(t, n - 1) for n in lengths]
        actions = controller.act_all([Observation(d.qpos[i], d.qvel[i], d.extras[i])
                                      for d, i in zip(trajectories, at, strict=True)])  # fmt: skip
        for k, n in enumerate(lengths):
            if t < n:
                predicted[k].append(actions[k])
    expert = [np.asarray(d.action[:n], dtype=np.float64) for d, n in zip(trajectories, lengths, strict=True)]
    ours, theirs = np.concatenate([np.asarray(p) for p in predicted]), np.concatenate(expert)
    return OpenLoopError(steps=len(theirs), mse=float(((ours - theirs) ** 2).mean()),
                         zero_mse=float((theirs**2).mean()),
                         correlation=float(np.corrcoef(ours.ravel(), theirs.ravel())[0, 1]))  # fmt: skip


def unseen_trajectories(task: str, support_ids: Sequence[int], count: int) -> list[Trajectory]:
    """Up to `count` of the task's trajectories outside the support, best expert stage first."""
    dataset, support = TaskDataset(task), set(support_ids)
    metas = [m for m in dataset.metas() if m.index not in support]
    return [dataset[m.index] for m in sorted(metas, key=lambda m: (-m.stage, m.index))[:count]]


def negated_actions(demos: Sequence[Trajectory]) -> list[Trajectory]:
    """Copies of the trajectories with every control negated (token actions are linear in the controls, so
    they are negated too)."""
    return [dataclasses.replace(d, action=-d.action) for d in demos]
