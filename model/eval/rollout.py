"""Closed-loop rollouts of a controller on a suite task, from fixed initial-state seeds.

Every seed's episode runs side by side, one environment each, and the controller gets each step's
observations together: ours steps its sessions in one model call (`step_many`), which reads sigma's demo
keys once per step for all of them; a baseline predicts every episode's action in one batched forward.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from metacontroller.model.suite import EPISODE_STEPS, TaskEnv
from metacontroller.model.suite.environment import Observation


class LockstepController(Protocol):
    def start(self, episodes: int) -> None:
        """New episodes, as many as there are seeds."""

    def act_all(self, observations: Sequence[Observation]) -> np.ndarray:
        """One observation per episode -> actuator controls (episodes, nu)."""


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
    controller: LockstepController,
    seeds: Sequence[int],
    action_noise: float = 0.0,
    video: Path | None = None,
) -> Rollouts:
    """Return per seed, all episodes side by side. `action_noise` adds uniform noise of that fraction of
    each actuator's range (the paper's robustness study), drawn episode by episode in seed order; `video`
    writes the first episode as an animated GIF."""
    if not seeds:
        raise ValueError("a rollout needs at least one initial-state seed")
    envs = [TaskEnv(task) for _ in seeds]
    low, high = envs[0].action_bounds()
    noise = np.random.default_rng(0)
    noises = [noise.uniform(-action_noise, action_noise, size=(EPISODE_STEPS, len(low))) * (high - low)
              for _ in seeds] if action_noise else None  # fmt: skip
    observations = [env.reset(seed=seed) for env, seed in zip(envs, seeds, strict=True)]
    controller.start(len(seeds))
    totals = [0.0] * len(seeds)
    frames: list[np.ndarray] = []
    while not envs[0].done:
        actions = controller.act_all(observations)
        for k, env in enumerate(envs):
            action = actions[k] if noises is None else actions[k] + noises[k][env.steps]
            observations[k], reward = env.step(np.clip(action, low, high))
            totals[k] += reward
        if video is not None and envs[0].steps % 2 == 0:
            frames.append(envs[0].physics.render(height=240, width=320, camera_id=0))
    if video is not None:
        _write_gif(frames, video)
    return Rollouts(returns=tuple(totals), seeds=tuple(seeds))


def _write_gif(frames: list[np.ndarray], path: Path) -> None:
    from PIL import Image  # optional: only video output needs Pillow

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
