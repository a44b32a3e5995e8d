import numpy as np
import pytest

from metacontroller.model.eval.rollout import rollout
from metacontroller.model.eval.scores import normalize


class Constant:
    def __init__(self, value: float) -> None:
        self.value, self.resets = value, 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, qpos, qvel, extras=None):
        return np.full(1, self.value)


def test_rollout_is_deterministic_per_seed_and_resets_the_controller():
    controller = Constant(0.0)
    first = rollout("pendulum-spin", controller, seeds=[5, 6])
    again = rollout("pendulum-spin", controller, seeds=[5, 6])
    assert first.returns == again.returns and controller.resets == 4
    assert len(first.returns) == 2 and first.stderr >= 0.0


def test_action_noise_changes_the_outcome():
    calm = rollout("pendulum-spin", Constant(1.0), seeds=[1])
    noisy = rollout("pendulum-spin", Constant(1.0), seeds=[1], action_noise=0.5)
    assert calm.returns != noisy.returns


class ConstantLockstep:
    """Constant controls for every episode of a lockstep rollout."""

    def __init__(self, value: float) -> None:
        self.value, self.starts = value, []

    def start(self, episodes: int) -> None:
        self.starts.append(episodes)

    def act_all(self, observations):
        return np.full((len(observations), 1), self.value)


def test_lockstep_rollout_runs_every_seed_at_once_with_the_same_noise_draws():
    seeds = [1, 2, 3]
    one = rollout("pendulum-spin", Constant(0.5), seeds, action_noise=0.3)
    lockstep = ConstantLockstep(0.5)
    together = rollout("pendulum-spin", lockstep, seeds, action_noise=0.3)
    assert lockstep.starts == [3]
    assert together.returns == one.returns and together.seeds == tuple(seeds)


def test_normalized_score_is_zero_at_random_and_100_at_expert():
    assert normalize(10.0, "pendulum-spin", expert=110.0, random=10.0) == 0.0
    assert normalize(110.0, "pendulum-spin", expert=110.0, random=10.0) == pytest.approx(100.0)
