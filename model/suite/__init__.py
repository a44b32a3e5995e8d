"""The 13 embodiments and 39 tasks: dm_control's own plus this project's XMLs and rewards.

Importing this package registers every family; `TASKS` and `EMBODIMENTS` are then complete.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first dm_control import

from metacontroller.model.suite import (  # noqa: E402, F401  (imported to register)
    acrobot,
    ball_in_cup,
    cartpole,
    cheetah,
    hopper,
    pendulum,
    point_mass,
    reacher,
    walker,
    wolf,
)
from metacontroller.model.suite.environment import ACTION_REPEAT, EPISODE_STEPS, TaskEnv  # noqa: E402
from metacontroller.model.suite.registry import EMBODIMENTS, TASKS, embodiment_spec  # noqa: E402

__all__ = ["ACTION_REPEAT", "EMBODIMENTS", "EPISODE_STEPS", "TASKS", "TaskEnv", "embodiment_spec"]
