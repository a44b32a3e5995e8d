"""Shared helper for family modules: a dm_control environment whose horizon the TaskEnv owns."""

from dm_control.rl import control
from dm_control.suite import base


def environment(physics, task: base.Task, control_timestep: float | None = None) -> control.Environment:
    # TaskEnv counts the 500 control steps itself, so dm_control's own time limit must never fire.
    kwargs = {} if control_timestep is None else {"control_timestep": control_timestep}
    return control.Environment(physics, task, time_limit=float("inf"), **kwargs)
