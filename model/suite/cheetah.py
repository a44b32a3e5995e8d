"""Half-cheetah (dm_control run) and this project's ten other cheetah tasks.

Rewards are products and weighted means of named `rewards.tolerance` terms over a few body quantities, so
the same functions score a single state (the dm_control task) or arrays of states (a planner's rollouts).
"""

import numpy as np
from dm_control.suite import cheetah
from dm_control.utils import rewards

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

INF = float("inf")
RUN_SPEED = 10.0
"""dm_control's cheetah run speed (m/s)."""
BACKWARD_SPEED = 8.0
"""Backward running speed (m/s) that earns the full run_backwards reward."""
ONE_LEG_SPEED = 6.0
"""Speed (m/s) of run_front / run_back, running on one pair of legs."""
STAND_HEIGHT = 1.2
"""Mean height (m) of torso and raised foot for the stand tasks."""
FOOT_UP = 0.5
"""Height (m) of a foot held in the air."""
TORSO_UP = 0.6
"""Torso height (m) while running on one pair of legs."""
LIE_HEIGHT = 0.25
"""Torso and feet height (m) below which the cheetah is lying down."""
SPIN_SPEED = 8.0
"""Pitch rate (rad/s) of the flips."""

register_embodiment(Embodiment("cheetah", cheetah.get_model_and_assets))


def body_state(physics) -> dict[str, float]:
    """The quantities every cheetah reward is built from."""
    z = physics.named.data.xpos[["torso", "bfoot", "ffoot"], "z"]
    return {
        "torso_z": float(z[0]),
        "bfoot_z": float(z[1]),
        "ffoot_z": float(z[2]),
        "speed": float(physics.speed()),
        "pitch_rate": float(physics.named.data.qvel["rooty"][0]),
        "upright": float(physics.named.data.xmat["torso", "zz"]),
    }


def _still(speed):
    return rewards.tolerance(speed, bounds=(-0.5, 0.5), margin=2.0)


def _low(z):
    return rewards.tolerance(z, bounds=(-INF, LIE_HEIGHT), margin=LIE_HEIGHT)


def _stand_on(s, raised_foot: str):
    mean_height = (s["torso_z"] + s[raised_foot]) / 2
    height = rewards.tolerance(mean_height, bounds=(STAND_HEIGHT, INF), margin=STAND_HEIGHT / 2)
    return (5 * height + _still(s["speed"])) / 6


def _run_on(s, raised_foot: str):
    foot_up = rewards.tolerance(s[raised_foot], bounds=(FOOT_UP, INF), margin=FOOT_UP / 2)
    torso_up = rewards.tolerance(s["torso_z"], bounds=(TORSO_UP, INF), margin=TORSO_UP / 2)
    fast = rewards.tolerance(s["speed"], bounds=(ONE_LEG_SPEED, INF), margin=ONE_LEG_SPEED, sigmoid="linear")
    return (3 * foot_up + 2 * torso_up) / 5 * (5 * fast + 1) / 6


def _flip(s, direction: float):
    spin = rewards.tolerance(
        direction * s["pitch_rate"], bounds=(SPIN_SPEED, INF), margin=SPIN_SPEED, sigmoid="linear"
    )
    moving = rewards.tolerance(direction * s["speed"], bounds=(0.5, INF), margin=1.0, sigmoid="linear")
    return (2 * spin + moving) / 3


def run_backwards(s):
    return rewards.tolerance(
        s["speed"], bounds=(-INF, -BACKWARD_SPEED), margin=BACKWARD_SPEED, sigmoid="linear"
    )


def stand_front(s):
    """Balance on the front legs, back foot high."""
    return _stand_on(s, "bfoot_z")


def stand_back(s):
    """Balance on the back legs, front foot high."""
    return _stand_on(s, "ffoot_z")


def jump(s):
    return (stand_front(s) + stand_back(s)) / 2


def run_front(s):
    """Run forward on the front legs."""
    return _run_on(s, "bfoot_z")


def run_back(s):
    """Run forward on the back legs."""
    return _run_on(s, "ffoot_z")


def lie_down(s):
    return (3 * _low(s["torso_z"]) + (_low(s["bfoot_z"]) + _low(s["ffoot_z"])) / 2) / 4


def legs_up(s):
    """Lie on the back with both feet above the torso."""
    upside_down = rewards.tolerance(s["upright"], bounds=(-1.0, -0.9), margin=1.0, sigmoid="linear")
    feet_up = rewards.tolerance(
        np.minimum(s["bfoot_z"], s["ffoot_z"]) - s["torso_z"], bounds=(0.3, INF), margin=0.3
    )
    return (3 * upside_down + 2 * feet_up) / 5


def flip(s):
    return _flip(s, 1.0)


def flip_backwards(s):
    return _flip(s, -1.0)


REWARDS = {
    f.__name__: f
    for f in (
        run_backwards,
        stand_front,
        stand_back,
        jump,
        run_front,
        run_back,
        lie_down,
        legs_up,
        flip,
        flip_backwards,
    )
}
"""Custom task -> reward of a body_state (scalars or arrays)."""


class CustomCheetah(cheetah.Cheetah):
    def __init__(self, task: str, random=None):
        self._reward = REWARDS[task]
        super().__init__(random=random)

    def get_reward(self, physics):
        return float(self._reward(body_state(physics)))


def _physics():
    return cheetah.Physics.from_xml_string(*cheetah.get_model_and_assets())


@register_task("cheetah", "run")
def run(random):
    return environment(_physics(), cheetah.Cheetah(random=random))


def _register_custom(task: str) -> None:
    register_task("cheetah", task)(lambda random: environment(_physics(), CustomCheetah(task, random=random)))


for _task in REWARDS:
    _register_custom(_task)
