from dataclasses import dataclass

import numpy as np
import pytest
from support.demos import rollout_demos

from metacontroller.model.embodiment import ActionCodec
from metacontroller.model.eval.open_loop import negated_actions, open_loop_error
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.policy import AdapterRuntime
from metacontroller.model.train.finetune import FinetuneConfig, finetune
from metacontroller.model.weights import Backbone


@dataclass(frozen=True)
class Demo:
    qpos: np.ndarray
    qvel: np.ndarray
    extras: np.ndarray
    action: np.ndarray


@pytest.fixture(scope="module")
def tuned():
    config = ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, dropout=0.0, drop_path=0.0,
                         n_embodiment_slots=1, n_task_slots=1)  # fmt: skip
    backbone = Backbone.random(config)
    env, demos = rollout_demos("pendulum-swingup", count=3, steps=20)
    adapter = finetune(backbone, env.spec, demos[:2], env.name, FinetuneConfig(steps=1, batch_size=1))
    return backbone, adapter, env.spec, demos


@pytest.fixture(scope="module")
def policy_and_demos(tuned):
    backbone, adapter, spec, demos = tuned
    return AdapterRuntime(backbone, adapter, spec, demos[:2]).new_group(), demos


def test_open_loop_error_gives_every_trajectory_an_episode_of_its_own(policy_and_demos):
    policy, demos = policy_and_demos
    once = open_loop_error(policy, [demos[2]])
    twice = open_loop_error(policy, [demos[2], demos[2]])  # a history shared between them would differ
    assert twice.steps == 2 * once.steps == 40
    # Up to float summation order: sessions stepped together (`step_many`).
    assert twice.mse == pytest.approx(once.mse, rel=1e-4)
    assert twice.correlation == pytest.approx(once.correlation, rel=1e-4)


def test_open_loop_error_over_trajectories_of_different_lengths(policy_and_demos):
    policy, demos = policy_and_demos
    short = Demo(demos[1].qpos[:7], demos[1].qvel[:7], demos[1].extras[:7], demos[1].action[:7])
    both = open_loop_error(policy, [short, demos[2]])
    alone = [open_loop_error(policy, [d]) for d in (short, demos[2])]
    assert both.steps == 7 + 20
    assert both.mse == pytest.approx((7 * alone[0].mse + 20 * alone[1].mse) / 27, rel=1e-4)


def test_open_loop_error_compares_the_first_steps_against_the_expert_scale(policy_and_demos):
    policy, demos = policy_and_demos
    error = open_loop_error(policy, demos[1:], steps=5)
    expert = np.concatenate([d.action[:5] for d in demos[1:]])
    assert error.steps == 10 and error.zero_mse == pytest.approx(float((expert**2).mean()))
    assert error.mse > 0 and -1 <= error.correlation <= 1
    with pytest.raises(ValueError, match="at least one trajectory"):
        open_loop_error(policy, [])


def test_negated_support_negates_the_token_actions_and_changes_what_a_random_backbone_does(tuned):
    backbone, adapter, spec, demos = tuned
    negated = negated_actions([Demo(d.qpos, d.qvel, d.extras, d.action) for d in demos[:2]])
    codec = ActionCodec(spec)
    for original, flipped in zip(demos[:2], negated, strict=True):
        assert np.array_equal(flipped.qpos, original.qpos) and np.array_equal(flipped.qvel, original.qvel)
        assert np.allclose(codec.encode(flipped.action), -codec.encode(original.action))
    runtime = AdapterRuntime(backbone, adapter, spec, demos[:2])
    flipped = AdapterRuntime(backbone, adapter, spec, negated)
    assert open_loop_error(flipped.new_group(), [demos[2]]).mse != pytest.approx(
        open_loop_error(runtime.new_group(), [demos[2]]).mse)
