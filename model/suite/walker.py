"""Planar walker (dm_control stand / walk / run) and this project's seven other walker tasks."""

from dm_control.suite import walker
from dm_control.utils import rewards

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

INF = float("inf")
CONTROL_TIMESTEP = 0.025
STAND_HEIGHT = 1.2
"""dm_control's walker stand height (m)."""
BACKWARD_SPEED = 1.0
"""Backward walking speed (m/s) of walk_backwards."""
FOOT_HIGH = 1.0
"""Height (m) of a raised foot (arabesque, legs_up)."""
ON_GROUND = 0.08
"""Height (m) below which a foot or the torso rests on the floor."""
HEADSTAND_FEET = 1.1
"""Feet height (m) of the headstand."""
LIE_HEIGHT = 0.3
"""Torso height (m) below which the walker lies on the floor."""
SPIN_SPEED = 6.0
"""Pitch rate (rad/s) of flip (+) and backflip (-)."""

register_embodiment(Embodiment("walker", walker.get_model_and_assets))


def body_state(physics) -> dict[str, float]:
    """The quantities every walker reward is built from."""
    z = physics.named.data.xpos[["torso", "right_foot", "left_foot", "right_thigh", "left_thigh"], "z"]
    return {
        "torso_z": float(z[0]),
        "foot_high": float(max(z[1], z[2])),
        "foot_low": float(min(z[1], z[2])),
        "feet_min": float(min(z[1], z[2])),
        "thigh_max": float(max(z[3], z[4])),
        "upright": float(physics.torso_upright()),
        "speed": float(physics.horizontal_velocity()),
        "pitch_rate": float(physics.named.data.qvel["rooty"][0]),
    }


def _upright(s):
    return (1 + s["upright"]) / 2


def _stand(s):
    standing = rewards.tolerance(s["torso_z"], bounds=(STAND_HEIGHT, INF), margin=STAND_HEIGHT / 2)
    return (3 * standing + _upright(s)) / 4


def _low(z, bound: float):
    return rewards.tolerance(z, bounds=(-INF, bound), margin=0.5)


def _spin(s, direction: float):
    spin = rewards.tolerance(
        direction * s["pitch_rate"], bounds=(SPIN_SPEED, INF), margin=SPIN_SPEED, sigmoid="linear"
    )
    airborne = rewards.tolerance(s["torso_z"], bounds=(0.8, INF), margin=0.5)
    return (3 * spin + airborne) / 4


def walk_backwards(s):
    backwards = rewards.tolerance(
        s["speed"],
        bounds=(-INF, -BACKWARD_SPEED),
        margin=BACKWARD_SPEED / 2,
        value_at_margin=0.5,
        sigmoid="linear",
    )
    return _stand(s) * (5 * backwards + 1) / 6


def arabesque(s):
    """Stand on one foot, the other raised high behind, torso upright."""
    raised = rewards.tolerance(s["foot_high"], bounds=(FOOT_HIGH, INF), margin=FOOT_HIGH / 2)
    planted = _low(s["foot_low"], ON_GROUND)
    return (3 * raised + _upright(s)) / 4 * planted


def lie_down(s):
    return (3 * _low(s["torso_z"], LIE_HEIGHT) + _low(s["thigh_max"], LIE_HEIGHT)) / 4


def legs_up(s):
    """Lie on the floor with both feet up in the air."""
    feet_up = rewards.tolerance(s["feet_min"], bounds=(FOOT_HIGH, INF), margin=FOOT_HIGH / 2)
    return (3 * feet_up + _low(s["torso_z"], LIE_HEIGHT)) / 4


def headstand(s):
    feet_up = rewards.tolerance(s["feet_min"], bounds=(HEADSTAND_FEET, INF), margin=HEADSTAND_FEET / 2)
    return (3 * feet_up + (1 - s["upright"]) / 2) / 4


def flip(s):
    return _spin(s, 1.0)


def backflip(s):
    return _spin(s, -1.0)


REWARDS = {f.__name__: f for f in (walk_backwards, arabesque, lie_down, legs_up, headstand, flip, backflip)}
"""Custom task -> reward of a body_state (scalars or arrays)."""
SPLITS = {"walk_backwards": "test"}


class CustomWalker(walker.PlanarWalker):
    def __init__(self, task: str, random=None):
        self._reward = REWARDS[task]
        super().__init__(move_speed=0, random=random)

    def get_reward(self, physics):
        return float(self._reward(body_state(physics)))


def _physics():
    return walker.Physics.from_xml_string(*walker.get_model_and_assets())


def _register_standard(task: str, speed: float) -> None:
    register_task("walker", task)(
        lambda random: environment(_physics(), walker.PlanarWalker(speed, random=random), CONTROL_TIMESTEP)
    )


def _register_custom(task: str) -> None:
    register_task("walker", task, split=SPLITS.get(task, "train"))(
        lambda random: environment(_physics(), CustomWalker(task, random=random), CONTROL_TIMESTEP)
    )


for _task, _speed in (("stand", 0.0), ("walk", 1.0), ("run", 8.0)):
    _register_standard(_task, _speed)
for _task in REWARDS:
    _register_custom(_task)
