"""A suite task as the rest of the project sees it: action repeat 2, 500 control steps, joint-space state.

`TaskEnv` wraps a dm_control environment; its observation is what a client streams to the service
(`qpos`, `qvel`, `extras`), and every episode starts from a seed so that initial states are reproducible.
"""

from dataclasses import dataclass

import numpy as np
from dm_control.rl import control

from metacontroller.model.embodiment.spec import EmbodimentSpec
from metacontroller.model.suite.registry import EMBODIMENTS, TASKS, embodiment_spec

ACTION_REPEAT = 2
"""Environment steps per control step (paper protocol)."""

EPISODE_STEPS = 500
"""Control steps per episode (1,000 environment steps, so returns are out of ~1,000)."""


@dataclass(frozen=True)
class Observation:
    qpos: np.ndarray
    qvel: np.ndarray
    extras: np.ndarray


class TaskEnv:
    def __init__(self, name: str, seed: int = 0) -> None:
        if name not in TASKS:
            raise KeyError(f"unknown task {name!r}; see `metacontroller suite list`")
        self.info = TASKS[name]
        self.embodiment = EMBODIMENTS[self.info.embodiment]
        self.spec: EmbodimentSpec = embodiment_spec(self.info.embodiment)
        self._random = np.random.RandomState(seed)
        self.env: control.Environment = self.info.make(self._random)
        self.physics = self.env.physics
        self.steps = 0

    @property
    def name(self) -> str:
        return self.info.name

    @property
    def done(self) -> bool:
        return self.steps >= EPISODE_STEPS

    def observation(self) -> Observation:
        data = self.physics.data
        extras_fn = self.embodiment.extras
        extras = np.asarray(extras_fn(self.physics), dtype=np.float64) if extras_fn else np.zeros(0)
        return Observation(qpos=np.array(data.qpos), qvel=np.array(data.qvel), extras=extras)

    def reset(self, seed: int | None = None) -> Observation:
        """Start an episode; with a seed, the initial state is a pure function of (task, seed)."""
        if seed is not None:
            self._random.seed(seed)
        self.env.reset()
        self.steps = 0
        return self.observation()

    def step(self, action: np.ndarray) -> tuple[Observation, float]:
        """Apply `action` (actuator controls) for ACTION_REPEAT env steps; return the summed reward."""
        if self.done:
            raise RuntimeError(f"episode of {self.name} is over after {EPISODE_STEPS} steps; call reset()")
        reward = 0.0
        for _ in range(ACTION_REPEAT):
            reward += float(self.env.step(action).reward or 0.0)
        self.steps += 1
        return self.observation(), reward

    def physics_state(self) -> np.ndarray:
        """Full simulator state (mjSTATE_FULLPHYSICS-like via dm_control) to restart from exactly here."""
        return np.array(self.physics.get_state())

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        spec = self.env.action_spec()
        return np.asarray(spec.minimum), np.asarray(spec.maximum)
