"""Wolf: this project's planar quadruped (assets/wolf.xml), scored with dm_control's PlanarWalker rewards."""

from pathlib import Path

from dm_control.suite import common, walker

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

CONTROL_TIMESTEP = 0.02
WALK_SPEED = 1.0
RUN_SPEED = 8.0


def model():
    return (Path(__file__).parent / "assets" / "wolf.xml").read_text(), common.ASSETS


register_embodiment(Embodiment("wolf", model))


def _env(speed: float, random):
    # walker.Physics reads the torso height, uprightness and the torso_subtreelinvel sensor by name,
    # all of which wolf.xml defines the same way.
    physics = walker.Physics.from_xml_string(*model())
    return environment(physics, walker.PlanarWalker(move_speed=speed, random=random), CONTROL_TIMESTEP)


@register_task("wolf", "walk", split="test")
def walk(random):
    return _env(WALK_SPEED, random)


@register_task("wolf", "run", split="test")
def run(random):
    return _env(RUN_SPEED, random)
