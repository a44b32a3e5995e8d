"""Pendulum (dm_control): swing up, and this project's spin task."""

import numpy as np
from dm_control.suite import pendulum
from dm_control.utils import rewards

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

SPIN_SPEED = 9.0
"""Angular speed (rad/s) that earns the full spin reward."""

register_embodiment(Embodiment("pendulum", pendulum.get_model_and_assets))


def spin_reward(angular_velocity: np.ndarray) -> np.ndarray:
    return rewards.tolerance(
        np.abs(angular_velocity), bounds=(SPIN_SPEED, float("inf")), margin=SPIN_SPEED / 2, sigmoid="linear"
    )


class Spin(pendulum.SwingUp):
    def get_reward(self, physics):
        return spin_reward(physics.angular_velocity()[0])


def _physics():
    return pendulum.Physics.from_xml_string(*pendulum.get_model_and_assets())


@register_task("pendulum", "swingup")
def swingup(random):
    return environment(_physics(), pendulum.SwingUp(random=random))


@register_task("pendulum", "spin")
def spin(random):
    return environment(_physics(), Spin(random=random))
