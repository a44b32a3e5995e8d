"""Planar reachers: dm_control's two-link arm, and this project's three- and four-link arms.

All use dm_control's sparse reacher reward (finger within the target); the extras are the finger-to-target
vector in the arena plane.
"""

from pathlib import Path

import numpy as np
from dm_control.suite import common, reacher

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

ASSETS = Path(__file__).parent / "assets"
EASY_TARGET = 0.05
"""Target radius (m) of the easy tasks."""
HARD_TARGET = 0.015
"""Target radius (m) of the hard tasks."""


def to_target(physics) -> np.ndarray:
    return physics.finger_to_target()


def _own_model(filename: str):
    return lambda: ((ASSETS / filename).read_text(), common.ASSETS)


register_embodiment(Embodiment("reacher", reacher.get_model_and_assets, extras_dim=2, extras=to_target))
register_embodiment(Embodiment("reacher_three", _own_model("reacher_three.xml"), 2, to_target))
register_embodiment(Embodiment("reacher_four", _own_model("reacher_four.xml"), 2, to_target))


def _env(model, target_size: float, random):
    return environment(reacher.Physics.from_xml_string(*model()), reacher.Reacher(target_size, random=random))


@register_task("reacher", "hard")
def hard(random):
    return _env(reacher.get_model_and_assets, HARD_TARGET, random)


@register_task("reacher_three", "hard")
def three_hard(random):
    return _env(_own_model("reacher_three.xml"), HARD_TARGET, random)


@register_task("reacher_four", "easy", split="test")
def four_easy(random):
    return _env(_own_model("reacher_four.xml"), EASY_TARGET, random)


@register_task("reacher_four", "hard", split="test")
def four_hard(random):
    return _env(_own_model("reacher_four.xml"), HARD_TARGET, random)
