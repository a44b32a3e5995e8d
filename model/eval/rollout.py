"""Closed-loop rollouts of a controller on a suite task, from fixed initial-state seeds.

A `Controller` runs one episode at a time. A `LockstepController` runs all of them side by side, one
environment per seed, and gets each step's observations together: ours steps its sessions in one model
call (`step_many`), which reads sigma's demo keys once per step for all of them.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from metacontroller.model.suite import EPISODE_STEPS, TaskEnv
from metacontroller.model.suite.environment import Observation


class Controller(Protocol):
    def reset(self) -> None: ...

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray: ...


@runtime_checkable
class LockstepController(Protocol):
    def start(self, episodes: int) -> None:
        """New episodes, as many as there are seeds."""

    def act_all(self, observations: Sequence[Observation]) -> np.ndarray:
        """One observation per episode -> actuator controls (episodes, nu)."""


class _OneAtATime:
    """A `Controller` as a `LockstepController` of one episode."""

    def __init__(self, controller: Controller) -> None:
        self.controller = controller

    def start(self, episodes: int) -> None:
        self.controller.reset()

    def act_all(self, observations: Sequence[Observation]) -> np.ndarray:
        (obs,) = observations
        return self.controller.act(obs.qpos, obs.qvel, obs.extras)[None]


@dataclass(frozen=True)
class Rollouts:
    returns: tuple[float, ...]
    seeds: tuple[int, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def stderr(self) -> float:
        n = len(self.returns)
        return float(np.std(self.returns, ddof=1) / np.sqrt(n)) if n > 1 else 0.0


def rollout(
    task: str,
    controller: Controller | LockstepController,
    seeds: Sequence[int],
    action_noise: float = 0.0,
    video: Path | None = None,
) -> Rollouts:
    """Return per seed. `action_noise` adds uniform noise of that fraction of each actuator's range (the
    paper's robustness study; the same draws for either kind of controller); `video` writes the first
    episode as an animated GIF."""
    group: LockstepController
    if isinstance(controller, LockstepController):
        group, size = controller, max(len(seeds), 1)
    else:
        group, size = _OneAtATime(controller), 1
    envs = [TaskEnv(task) for _ in range(size)]
    low, high = envs[0].action_bounds()
    noise = np.random.default_rng(0)
    frames: list[np.ndarray] = []
    returns: list[float] = []
    for first in range(0, len(seeds), size):
        batch = seeds[first:first + size]
        # Each episode's noise in one draw, in seed order: the numbers a step-by-step draw would give.
        noises = [noise.uniform(-action_noise, action_noise, size=(EPISODE_STEPS, len(low))) * (high - low)
                  for _ in batch] if action_noise else None  # fmt: skip
        observations = [env.reset(seed=seed) for env, seed in zip(envs, batch, strict=True)]
        group.start(len(batch))
        totals = [0.0] * len(batch)
        while not envs[0].done:
            actions = group.act_all(observations)
            for k, env in enumerate(envs):
                action = actions[k] if noises is None else actions[k] + noises[k][env.steps]
                observations[k], reward = env.step(np.clip(action, low, high))
                totals[k] += reward
            if video is not None and first == 0 and envs[0].steps % 2 == 0:
                frames.append(envs[0].physics.render(height=240, width=320, camera_id=0))
        returns += totals
    if video is not None:
        _write_gif(frames, video)
    return Rollouts(returns=tuple(returns), seeds=tuple(seeds))


def _write_gif(frames: list[np.ndarray], path: Path) -> None:
    from PIL import Image  # optional: only video output needs Pillow

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
