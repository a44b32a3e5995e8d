"""The planner scores exactly what the task would pay for the same open-loop plan."""

import mujoco
import numpy as np
import pytest

from metacontroller.model.experts.planner import FULL, PlannerConfig, SamplingPlanner
from metacontroller.model.suite import TaskEnv


@pytest.mark.parametrize("task", ["cheetah-run", "hopper-stand", "point_mass-easy"])
def test_planned_return_equals_executed_return(task: str) -> None:
    env = TaskEnv(task)
    env.reset(seed=1)
    planner = SamplingPlanner(env, PlannerConfig(horizon=8, knots=3), np.random.default_rng(0))
    planner.shaping = None  # compare the true reward only
    low, high = env.action_bounds()
    knots = np.random.default_rng(1).uniform(low, high, size=(3, len(low)))
    state = np.empty(mujoco.mj_stateSize(planner.planning.model, FULL))
    mujoco.mj_getState(env.physics.model.ptr, env.physics.data.ptr, state, FULL)
    predicted = planner._score(knots[None], state, env.physics.data.qacc_warmstart)[0]
    executed = sum(env.step(planner.weights[h] @ knots)[1] for h in range(8))
    assert predicted == pytest.approx(executed, abs=1e-6)


def test_coarsening_must_divide_the_control_step() -> None:
    env = TaskEnv("hopper-stand")  # 4 physics steps per environment step
    with pytest.raises(ValueError, match="coarsen=3"):
        SamplingPlanner(env, PlannerConfig(coarsen=3), np.random.default_rng(0))
