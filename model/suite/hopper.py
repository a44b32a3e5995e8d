"""Hopper (dm_control): hop, stand, and this project's hop_backwards. All three are held out."""

import numpy as np
from dm_control.suite import hopper
from dm_control.utils import rewards

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

STAND_HEIGHT = 0.6
"""Torso-over-foot height (m) of dm_control's hopper stand term."""
BACKWARD_SPEED = 1.0
"""Backward speed (m/s) that earns the full hop_backwards speed term."""


def touch(physics) -> np.ndarray:
    """The task's extras: log(1 + toe and heel touch forces), as dm_control observes them."""
    return physics.touch()


register_embodiment(Embodiment("hopper", hopper.get_model_and_assets, extras_dim=2, extras=touch))


def hop_backwards_reward(height: np.ndarray, speed: np.ndarray) -> np.ndarray:
    standing = rewards.tolerance(height, (STAND_HEIGHT, 2))
    backwards = rewards.tolerance(
        speed, bounds=(-float("inf"), -BACKWARD_SPEED), margin=BACKWARD_SPEED / 2, sigmoid="linear"
    )
    return standing * backwards


class HopBackwards(hopper.Hopper):
    def __init__(self, random=None):
        super().__init__(hopping=True, random=random)

    def get_reward(self, physics):
        return hop_backwards_reward(physics.height(), physics.speed())


def _physics():
    return hopper.Physics.from_xml_string(*hopper.get_model_and_assets())


@register_task("hopper", "hop", split="test")
def hop(random):
    return environment(_physics(), hopper.Hopper(hopping=True, random=random), control_timestep=0.02)


@register_task("hopper", "hop_backwards", split="test")
def hop_backwards(random):
    return environment(_physics(), HopBackwards(random=random), control_timestep=0.02)


@register_task("hopper", "stand", split="test")
def stand(random):
    return environment(_physics(), hopper.Hopper(hopping=False, random=random), control_timestep=0.02)
