"""Ball-in-cup (dm_control catch) and this project's spin task: swing the ball around the cup fast."""

import numpy as np
from dm_control.suite import ball_in_cup
from dm_control.utils import rewards

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

SPIN_DISTANCE = 0.5
"""Ball-to-cup distance (m) that earns the full distance term (the string is ~0.3 m: a soft target)."""
SPIN_SPEED = 6.0
"""Ball speed (m/s) that earns the full speed term."""
START_IN_CUP = 0.9
"""Probability that a spin episode starts with the ball resting in the cup."""
BALL_IN_CUP_QPOS = (0.0, 0.0, 0.0, 0.33)
"""cup_x, cup_z, ball_x, ball_z with the ball resting inside the cup."""

register_embodiment(Embodiment("ball_in_cup", ball_in_cup.get_model_and_assets))


def spin_reward(in_cup: np.ndarray, distance: np.ndarray, ball_speed: np.ndarray) -> np.ndarray:
    far = rewards.tolerance(distance, bounds=(SPIN_DISTANCE, float("inf")), margin=SPIN_DISTANCE)
    fast = rewards.tolerance(ball_speed, bounds=(SPIN_SPEED, float("inf")), margin=SPIN_SPEED)
    return (1.0 - in_cup) * (far + 2.0 * fast) / 3.0


class Spin(ball_in_cup.BallInCup):
    def initialize_episode(self, physics):
        if self.random.uniform() < START_IN_CUP:
            # dm_control's reset context runs forward kinematics after this.
            physics.named.data.qpos[["cup_x", "cup_z", "ball_x", "ball_z"]] = BALL_IN_CUP_QPOS
        else:
            super().initialize_episode(physics)

    def get_reward(self, physics):
        velocity = physics.named.data.qvel[["ball_x", "ball_z"]]
        return spin_reward(
            physics.in_target(), np.linalg.norm(physics.ball_to_target()), np.linalg.norm(velocity)
        )


def _physics():
    return ball_in_cup.Physics.from_xml_string(*ball_in_cup.get_model_and_assets())


@register_task("ball_in_cup", "catch")
def catch(random):
    return environment(_physics(), ball_in_cup.BallInCup(random=random), control_timestep=0.02)


@register_task("ball_in_cup", "spin")
def spin(random):
    return environment(_physics(), Spin(random=random), control_timestep=0.02)
