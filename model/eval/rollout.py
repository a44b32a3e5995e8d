"""Closed-loop rollouts of a controller on a suite task, from fixed initial-state seeds."""

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from metacontroller.model.suite import TaskEnv


class Controller(Protocol):
    def reset(self) -> None: ...

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray: ...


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
    controller: Controller,
    seeds: Sequence[int],
    action_noise: float = 0.0,
    video: Path | None = None,
) -> Rollouts:
    """Return per seed. `action_noise` adds uniform noise of that fraction of each actuator's range (the
    paper's robustness study); `video` writes the first episode as an animated GIF."""
    env = TaskEnv(task)
    low, high = env.action_bounds()
    noise = np.random.default_rng(0)
    frames: list[np.ndarray] = []
    returns = []
    for episode, seed in enumerate(seeds):
        obs = env.reset(seed=seed)
        controller.reset()
        total = 0.0
        while not env.done:
            action = controller.act(obs.qpos, obs.qvel, obs.extras)
            if action_noise:
                action = action + noise.uniform(-action_noise, action_noise, size=action.shape) * (high - low)
            obs, reward = env.step(np.clip(action, low, high))
            total += reward
            if video is not None and episode == 0 and env.steps % 2 == 0:
                frames.append(env.physics.render(height=240, width=320, camera_id=0))
        returns.append(total)
    if video is not None:
        _write_gif(frames, video)
    return Rollouts(returns=tuple(returns), seeds=tuple(seeds))


def _write_gif(frames: list[np.ndarray], path: Path) -> None:
    from PIL import Image  # optional: only video output needs Pillow

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
