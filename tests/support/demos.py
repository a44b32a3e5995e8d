"""Demonstration-shaped trajectories for tests (random actions: shapes, not skill)."""

from types import SimpleNamespace

import numpy as np

from metacontroller.model.suite import TaskEnv


def rollout_demos(task: str, count: int, steps: int = 40) -> tuple[TaskEnv, list[SimpleNamespace]]:
    """Short random-action trajectories: enough to exercise tokenization, sampling and training."""
    env = TaskEnv(task)
    low, high = env.action_bounds()
    demos = []
    for seed in range(count):
        obs, rng = env.reset(seed=seed), np.random.default_rng(seed)
        rows = []
        for _ in range(steps):
            action = rng.uniform(low, high)
            rows.append((obs.qpos, obs.qvel, obs.extras, action))
            obs, _ = env.step(action)
        qpos, qvel, extras, action = (np.array(column) for column in zip(*rows, strict=True))
        demos.append(SimpleNamespace(qpos=qpos, qvel=qvel, extras=extras, action=action))
    return env, demos


def write_dataset(root, task: str, count: int, steps: int = 30, expert: str = "random",
                  episode_return: float = 0.0) -> None:  # fmt: skip
    """A tiny on-disk dataset of random-action trajectories in the project's format (`episode_return`: the
    expert return a normalized score divides by)."""
    from metacontroller.model.data.format import Trajectory, TrajectoryMeta, save
    from metacontroller.model.data.store import trajectory_path

    env, demos = rollout_demos(task, count, steps)
    for index, d in enumerate(demos):
        meta = TrajectoryMeta(task=task, embodiment=env.info.embodiment, embodiment_id=env.spec.id,
                              expert=expert, stage=index, seed=index, index=index, steps=steps,
                              episode_return=episode_return)  # fmt: skip
        trajectory = Trajectory(qpos=d.qpos, qvel=d.qvel, extras=d.extras, action=d.action,
                                reward=np.zeros(steps), init_state=np.zeros(3), meta=meta)  # fmt: skip
        path = trajectory_path(root, task, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        save(trajectory, path)
