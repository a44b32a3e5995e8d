"""Cart-pole with one pole (balance, swing-up) and with two poles (dm_control's two_poles)."""

from dm_control.suite import cartpole

from metacontroller.model.suite._build import environment
from metacontroller.model.suite.registry import Embodiment, register_embodiment, register_task

register_embodiment(Embodiment("cartpole", lambda: cartpole.get_model_and_assets(num_poles=1)))
register_embodiment(Embodiment("cartpole_two", lambda: cartpole.get_model_and_assets(num_poles=2)))


def _physics(num_poles: int):
    return cartpole.Physics.from_xml_string(*cartpole.get_model_and_assets(num_poles=num_poles))


@register_task("cartpole", "balance")
def balance(random):
    return environment(_physics(1), cartpole.Balance(swing_up=False, sparse=False, random=random))


@register_task("cartpole", "swingup")
def swingup(random):
    return environment(_physics(1), cartpole.Balance(swing_up=True, sparse=False, random=random))


@register_task("cartpole_two", "poles")
def poles(random):
    return environment(_physics(2), cartpole.Balance(swing_up=True, sparse=False, random=random))
