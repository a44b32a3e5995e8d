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
