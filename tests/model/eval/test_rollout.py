import numpy as np
import pytest

from metacontroller.model.eval.rollout import rollout
from metacontroller.model.eval.scores import normalize


class Constant:
    """Constant controls for every episode of a rollout."""

    def __init__(self, value: float) -> None:
        self.value, self.starts = value, []

    def start(self, episodes: int) -> None:
        self.starts.append(episodes)

    def act_all(self, observations):
        return np.full((len(observations), 1), self.value)


def test_rollout_runs_every_seed_at_once_and_is_deterministic_per_seed():
    controller = Constant(0.5)
    together = rollout("pendulum-spin", controller, seeds=[5, 6])
    alone = [rollout("pendulum-spin", controller, seeds=[seed]).returns[0] for seed in (5, 6)]
    assert controller.starts == [2, 1, 1]
    assert together.returns == tuple(alone) and together.seeds == (5, 6) and together.stderr >= 0.0
    with pytest.raises(ValueError, match="at least one"):
        rollout("pendulum-spin", controller, seeds=[])


def test_action_noise_changes_the_outcome_and_is_drawn_the_same_every_time():
    calm = rollout("pendulum-spin", Constant(1.0), seeds=[1, 2])
    noisy = rollout("pendulum-spin", Constant(1.0), seeds=[1, 2], action_noise=0.5)
    assert calm.returns != noisy.returns
    assert noisy.returns == rollout("pendulum-spin", Constant(1.0), seeds=[1, 2], action_noise=0.5).returns


def test_normalized_score_is_zero_at_random_and_100_at_expert():
    assert normalize(10.0, "pendulum-spin", expert=110.0, random=10.0) == 0.0
    assert normalize(110.0, "pendulum-spin", expert=110.0, random=10.0) == pytest.approx(100.0)
