"""Point mass (dm_control): two slide joints driven through two fixed tendons."""

from dm_control.suite import point_mass

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

register_embodiment(Embodiment("point_mass", point_mass.get_model_and_assets))


@register_task("point_mass", "easy")
def easy(random):
    physics = point_mass.Physics.from_xml_string(*point_mass.get_model_and_assets())
    return environment(physics, point_mass.PointMass(randomize_gains=False, random=random))
