"""The planner's vectorized rewards reproduce every task's own `get_reward` to 1e-12."""

import mujoco
import numpy as np
import pytest

from metacontroller.model.experts.probes import PlanningModel
from metacontroller.model.experts.rewards import REWARDS
from metacontroller.model.suite import TASKS, TaskEnv

ENV_STEPS = 40
SPARSE = ("reacher", "ball_in_cup", "hopper-hop", "pendulum-swingup")
"""Tasks whose reward is usually 0 under random actions."""


@pytest.mark.parametrize("task", sorted(TASKS))
def test_vectorized_reward_matches_get_reward(task: str) -> None:
    env = TaskEnv(task)
    env.reset(seed=3)
    planning = PlanningModel(env)
    data = mujoco.MjData(planning.model)
    low, high = env.action_bounds()
    actions = np.random.default_rng(0).uniform(low, high, size=(ENV_STEPS, len(low)))
    sensordata, expected = [], []
    for action in actions:
        expected.append(env.env.step(action).reward)
        # Re-create the reached state in the planning copy and read its probes.
        mujoco.mj_setState(planning.model, data, env.physics_state(), mujoco.mjtState.mjSTATE_PHYSICS)
        data.ctrl[:] = env.physics.data.ctrl
        mujoco.mj_forward(planning.model, data)
        sensordata.append(data.sensordata.copy())
    got = REWARDS[task](planning.readings(np.array(sensordata)), actions, planning)
    assert got.shape == (ENV_STEPS,)
    np.testing.assert_allclose(got, np.array(expected, dtype=np.float64), rtol=0, atol=1e-12)
    assert np.ptp(expected) > 0 or task.startswith(SPARSE), "reward never varied: proves nothing"
