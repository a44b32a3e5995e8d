"""Run a simulation under a session's control: dm_control environments or raw MjModel/MjData.

mujoco / dm_control are imported here only (the `sim` extra); the rest of the SDK never needs them.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from metacontroller.client.session import Session


@dataclass
class DriveResult:
    returns: list[float] = field(default_factory=list)
    """Sum of rewards per episode."""
    trajectories: list[dict[str, np.ndarray]] = field(default_factory=list)
    """Per episode: qpos [T,nq], qvel [T,nv], extras [T,k], action [T,nu], reward [T]."""
    server_time_ms: list[float] = field(default_factory=list)
    """Server compute time of every step."""


def drive(
    env: Any,
    session: Session,
    episodes: int = 1,
    extras: Callable[[Any], np.ndarray] | None = None,
    steps: int | None = None,
    step: Callable[[Any, Any, np.ndarray], float] | None = None,
) -> DriveResult:
    """Run `episodes` episodes to their end (or `steps` control steps each) and collect what happened.

    `env`: a dm_control `control.Environment`, or a `(MjModel, MjData)` pair (then `steps` is required and
    `step(model, data, action) -> reward` advances the physics; default: set ctrl, one mj_step, reward 0).
    `extras(env_or_data)` gives the task's extra observations when the session has `extras_dim > 0`.
    """
    if isinstance(env, tuple):
        return _drive_raw(env[0], env[1], session, episodes, extras, steps, step)
    result = DriveResult()
    for _ in range(episodes):
        timestep = env.reset()
        physics = env.physics
        rows: list[tuple] = []
        total = 0.0
        while not timestep.last() and (steps is None or len(rows) < steps):
            qpos, qvel = physics.data.qpos.copy(), physics.data.qvel.copy()
            x = np.asarray(extras(env), dtype=np.float64) if extras else np.zeros(0)
            action = session.act(qpos, qvel, x if extras else None, reset=not rows)
            result.server_time_ms.append(session.last_server_time_ms)
            timestep = env.step(action)
            reward = float(timestep.reward or 0.0)
            total += reward
            rows.append((qpos, qvel, x, action, reward))
        result.returns.append(total)
        result.trajectories.append(_stack(rows))
    return result


def _drive_raw(model, data, session: Session, episodes: int, extras, steps: int | None, step) -> DriveResult:
    import mujoco

    if steps is None:
        raise ValueError("driving a raw MjModel/MjData needs `steps`")

    def default_step(model, data, action: np.ndarray) -> float:
        data.ctrl[:] = action
        mujoco.mj_step(model, data)
        return 0.0

    step = step or default_step
    result = DriveResult()
    for _ in range(episodes):
        mujoco.mj_resetData(model, data)
        rows: list[tuple] = []
        total = 0.0
        for t in range(steps):
            qpos, qvel = data.qpos.copy(), data.qvel.copy()
            x = np.asarray(extras(data), dtype=np.float64) if extras else np.zeros(0)
            action = session.act(qpos, qvel, x if extras else None, reset=t == 0)
            result.server_time_ms.append(session.last_server_time_ms)
            reward = float(step(model, data, action))
            total += reward
            rows.append((qpos, qvel, x, action, reward))
        result.returns.append(total)
        result.trajectories.append(_stack(rows))
    return result


def _stack(rows: list[tuple]) -> dict[str, np.ndarray]:
    names = ("qpos", "qvel", "extras", "action", "reward")
    return {name: np.array([r[i] for r in rows]) for i, name in enumerate(names)}
