"""Check a trajectory against its embodiment and task; every message names the file, array and step."""

import numpy as np

from metacontroller.model.data.format import Trajectory
from metacontroller.model.embodiment.spec import EmbodimentSpec
from metacontroller.model.errors import InvalidDataError

CTRL_SLACK = 1e-3
"""Relative slack on control ranges: actions are stored as float16."""


def validate(trajectory: Trajectory, spec: EmbodimentSpec, task: str | None = None, source: str = "") -> None:
    """Raise InvalidDataError unless shapes, values and labels fit `spec` (and `task`, when given)."""
    where = source or f"trajectory {trajectory.meta.index} of {trajectory.meta.task}"
    meta = trajectory.meta
    if task is not None and meta.task != task:
        raise InvalidDataError(f"{where}: metadata says task {meta.task!r}, expected {task!r}")
    if meta.embodiment != spec.name or (meta.embodiment_id and meta.embodiment_id != spec.id):
        raise InvalidDataError(
            f"{where}: recorded for embodiment {meta.embodiment!r} ({meta.embodiment_id or 'no id'}), "
            f"not {spec.name!r} ({spec.id})"
        )
    steps = len(trajectory.action)
    if steps == 0:
        raise InvalidDataError(f"{where}: empty trajectory")
    widths = {"qpos": spec.nq, "qvel": spec.nv, "extras": spec.extras_dim, "action": spec.nu}
    for name, width in widths.items():
        array = getattr(trajectory, name)
        if array.shape != (steps, width):
            raise InvalidDataError(f"{where}: {name} has shape {array.shape}, expected ({steps}, {width})")
    if trajectory.reward.shape != (steps,):
        raise InvalidDataError(f"{where}: reward has shape {trajectory.reward.shape}, expected ({steps},)")
    if trajectory.init_state.ndim != 1:
        raise InvalidDataError(f"{where}: init_state has shape {trajectory.init_state.shape}, expected 1-D")
    for name in ("qpos", "qvel", "extras", "action", "reward", "init_state"):
        array = getattr(trajectory, name)
        bad = np.argwhere(~np.isfinite(array))
        if len(bad):
            raise InvalidDataError(f"{where}: {name} is not finite at step {bad[0][0]} ({tuple(bad[0])})")
    ctrl = spec.ctrlrange
    slack = CTRL_SLACK * np.maximum(np.abs(ctrl).max(1), 1.0)
    action = trajectory.action.astype(np.float64)
    outside = (action < ctrl[:, 0] - slack) | (action > ctrl[:, 1] + slack)
    if outside.any():
        step, actuator = np.argwhere(outside)[0]
        raise InvalidDataError(
            f"{where}: action[{step}, {actuator}] = {action[step, actuator]:.4g} is outside the ctrlrange "
            f"[{ctrl[actuator, 0]:.4g}, {ctrl[actuator, 1]:.4g}] of actuator "
            f"{spec.actuators[actuator].name!r}"
        )
