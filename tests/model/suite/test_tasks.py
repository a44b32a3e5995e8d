import numpy as np
import pytest

from metacontroller.model.embodiment import StateTokenizer
from metacontroller.model.eval.random_baseline import load_random_returns
from metacontroller.model.suite import ACTION_REPEAT, EPISODE_STEPS, TASKS, TaskEnv

HELD_OUT = {
    "hopper-hop", "hopper-hop_backwards", "hopper-stand", "reacher_four-easy", "reacher_four-hard",
    "wolf-walk", "wolf-run", "walker-walk_backwards",
}  # fmt: skip


def test_39_tasks_31_for_meta_training_8_held_out():
    assert len(TASKS) == 39
    assert {name for name, info in TASKS.items() if info.split == "test"} == HELD_OUT


@pytest.mark.parametrize("name", sorted(TASKS))
def test_task_resets_steps_and_rewards_in_unit_interval(name):
    env = TaskEnv(name)
    first = env.reset(seed=3)
    np.testing.assert_array_equal(env.reset(seed=3).qpos, first.qpos)  # seeded initial state
    spec = env.spec
    tokenizer = StateTokenizer(spec)
    low, high = env.action_bounds()
    rng = np.random.default_rng(0)
    obs = first
    for _ in range(15):
        obs, reward = env.step(rng.uniform(low, high))
        per_frame = env.env.task.get_reward(env.physics)
        assert 0.0 <= per_frame <= 1.0
        assert 0.0 <= reward <= ACTION_REPEAT
    assert obs.qpos.shape == (spec.nq,) and obs.qvel.shape == (spec.nv,)
    assert obs.extras.shape == (spec.extras_dim,)
    features = tokenizer(obs.qpos, obs.qvel, obs.extras if spec.extras_dim else None)
    assert np.all(np.isfinite(features))


def test_episode_ends_after_500_control_steps():
    env = TaskEnv("pendulum-swingup")
    env.reset(seed=0)
    for _ in range(EPISODE_STEPS):
        env.step(np.zeros(1))
    assert env.done
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(1))


def test_random_returns_cover_every_task():
    table = load_random_returns()
    assert set(table) == set(TASKS)
    assert all(0.0 <= value <= 1000.0 for value in table.values())
