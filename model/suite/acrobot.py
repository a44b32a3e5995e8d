"""Acrobot (dm_control): swing the two-link underactuated arm up."""

from dm_control.suite import acrobot

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

register_embodiment(Embodiment("acrobot", acrobot.get_model_and_assets))


@register_task("acrobot", "swingup")
def swingup(random):
    physics = acrobot.Physics.from_xml_string(*acrobot.get_model_and_assets())
    return environment(physics, acrobot.Balance(sparse=False, random=random))
