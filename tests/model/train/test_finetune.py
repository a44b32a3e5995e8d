import copy
import dataclasses

import numpy as np
import pytest
import torch
from support.demos import rollout_demos

from metacontroller.model.data.episodes import tokenize
from metacontroller.model.errors import AdapterMismatchError, InvalidDataError, InvalidInputError
from metacontroller.model.nn.adapters import adaptive_parameters
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.policy import AdapterRuntime
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.train.finetune import FinetuneConfig, finetune
from metacontroller.model.train.loop import TrainingCancelled
from metacontroller.model.weights import Backbone, SeenEmbodiment


def test_finetune_trains_only_the_adapter_and_serves(tiny_backbone, tmp_path):
    env, demos = rollout_demos("reacher_four-easy", count=3)
    shared_before = {k: v.clone() for k, v in tiny_backbone.model.state_dict().items()}
    events = []
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=6, batch_size=2,
                       event_every=2), on_event=events.append)  # fmt: skip
    assert [e["step"] for e in events] == [2, 4, 6]
    for k, v in tiny_backbone.model.state_dict().items():
        assert torch.equal(v, shared_before[k]), f"backbone tensor {k} changed"
    kinds = adaptive_parameters(tiny_backbone.model)
    assert set(adapter.tensors) == {f"{kind}.{name}" for name, kind in kinds.items()}

    path = tmp_path / "adapter.safetensors"
    adapter.save(path)
    loaded = Adapter.load(path, backbone_hash=tiny_backbone.hash)
    assert loaded.metadata["embodiment_id"] == env.spec.id and loaded.metadata["task"] == env.name

    policy = AdapterRuntime(tiny_backbone, loaded, env.spec, demos).new_policy()
    obs = env.reset(seed=7)
    low, high = env.action_bounds()
    for _ in range(12):
        action = policy.act(obs.qpos, obs.qvel, obs.extras)
        assert action.shape == (env.spec.nu,) and np.all((low <= action) & (action <= high))
        obs, _ = env.step(action)


def test_a_policy_group_steps_like_its_policies(tiny_backbone):
    env, demos = rollout_demos("reacher_four-easy", count=3)
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=2, batch_size=2))
    runtime = AdapterRuntime(tiny_backbone, adapter, env.spec, demos)
    group, alone = runtime.new_group(), [runtime.new_policy() for _ in range(3)]
    group.start(3)
    observations = [env.reset(seed=seed) for seed in range(3)]
    for step in range(12):  # past the 10-step history window
        together = group.act_all(observations)
        for k, (policy, obs) in enumerate(zip(alone, observations, strict=True)):
            np.testing.assert_allclose(together[k], policy.act(obs.qpos, obs.qvel, obs.extras), atol=1e-5)
        observations = [dataclasses.replace(o, qpos=o.qpos + 0.01 * (step + k))
                        for k, o in enumerate(observations)]  # fmt: skip
    with pytest.raises(ValueError, match="2 observations for 3 sessions"):
        group.act_all(observations[:2])


def test_adapter_from_another_backbone_is_refused(tiny_backbone, tmp_path):
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=20)
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=1, batch_size=1))
    adapter.save(tmp_path / "a.safetensors")
    with pytest.raises(AdapterMismatchError, match="trained on backbone"):
        Adapter.load(tmp_path / "a.safetensors", backbone_hash="sha256-other")
    (tmp_path / "junk.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(InvalidDataError, match="not a readable safetensors file"):
        Adapter.load(tmp_path / "junk.safetensors")


@pytest.mark.parametrize("bf16", [False, True])
def test_adapter_records_the_precision_it_trained_in(tiny_backbone, bf16):
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=20)
    config = FinetuneConfig(steps=1, batch_size=1, bf16=bf16)
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, config)
    assert adapter.metadata["metrics"]["precision"] == ("bf16" if bf16 else "fp32")


def test_new_robot_starts_from_the_closest_seen_layout(tiny_backbone):
    env, demos = rollout_demos("reacher_four-hard", count=2, steps=20)
    kinds = tuple(int(k) for k in env.spec.kind_ids)
    backbone = Backbone(tiny_backbone.model, tiny_backbone.config, tiny_backbone.hash,
                        embodiments={"other": SeenEmbodiment(0, (0,)), "same": SeenEmbodiment(1, kinds)},
                        tasks={"same-x": 1})  # fmt: skip
    adapter = finetune(backbone, env.spec, demos, env.name, FinetuneConfig(steps=1, batch_size=1))
    assert adapter.metadata["initialized_from"] == "same/same-x"


def test_new_task_starts_from_the_seen_task_that_best_predicts_the_demos(tiny_backbone):
    env, demos = rollout_demos("reacher_four-hard", count=2, steps=20)
    kinds = tuple(int(k) for k in env.spec.kind_ids)
    # A backbone that has "seen" this task: slot 1 holds an adapter trained on these demos, slot 0 does not.
    trained = finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=40, learning_rate=1e-2))
    model = copy.deepcopy(tiny_backbone.model)
    params = dict(model.named_parameters())
    with torch.no_grad():
        for name, kind in adaptive_parameters(model).items():
            params[name][1].copy_(trained.tensors[f"{kind}.{name}"])
    backbone = Backbone(model, tiny_backbone.config, tiny_backbone.hash, tasks={"same-a": 0, "same-b": 1},
                        embodiments={"same": SeenEmbodiment(1, kinds)})  # fmt: skip
    adapter = finetune(backbone, env.spec, demos, env.name, FinetuneConfig(steps=1, batch_size=2))
    losses = adapter.metadata["metrics"]["initial_losses"]
    assert set(losses) == {"same/same-a", "same/same-b"} and losses["same/same-b"] < losses["same/same-a"]
    assert adapter.metadata["initialized_from"] == "same/same-b"


def test_a_seen_robot_keeps_its_embodiment_slot_and_normalizer(tiny_backbone):
    env, demos = rollout_demos("reacher_four-hard", count=2, steps=20)
    kinds = tuple(int(k) for k in env.spec.kind_ids)
    fitted = tokenize(env.spec, demos).normalizer
    normalizer = {**fitted, "scale": (2.0 * np.array(fitted["scale"])).tolist()}
    # "lookalike" has the same layout and its task's slots come first; "same" is this robot.
    backbone = Backbone(tiny_backbone.model, tiny_backbone.config, tiny_backbone.hash,
                        embodiments={"lookalike": SeenEmbodiment(0, kinds),
                                     "same": SeenEmbodiment(1, kinds, normalizer, id=env.spec.id)},
                        tasks={"lookalike-a": 0, "same-b": 1})  # fmt: skip
    adapter = finetune(backbone, env.spec, demos, env.name, FinetuneConfig(steps=3, batch_size=2))
    assert adapter.metadata["seen_embodiment"] == "same" and adapter.metadata["normalizer"] == normalizer
    assert adapter.metadata["initialized_from"] == "same/same-b"
    assert set(adapter.metadata["metrics"]["initial_losses"]) == {"same/same-b"}
    # Both slots started from slot 1; only the task's moved.
    params = dict(backbone.model.named_parameters())
    moved: dict[str, list[bool]] = {"embodiment": [], "task": []}
    for name, kind in adaptive_parameters(backbone.model).items():
        moved[kind].append(not torch.equal(adapter.tensors[f"{kind}.{name}"], params[name].detach()[1]))
    assert not any(moved["embodiment"]) and any(moved["task"])


def test_cancel_and_bad_inputs(tiny_backbone):
    env, demos = rollout_demos("pendulum-swingup", count=1, steps=20)
    with pytest.raises(TrainingCancelled, match="cancelled at step 0"):
        finetune(tiny_backbone, env.spec, demos, env.name, should_stop=lambda: True)
    with pytest.raises(InvalidDataError, match="at least 10 needed"):
        finetune(tiny_backbone, env.spec, [rollout_demos("pendulum-swingup", 1, steps=5)[1][0]], env.name)
    with pytest.raises(InvalidInputError, match="steps must be a positive integer"):
        FinetuneConfig(steps=0)
    with pytest.raises(InvalidInputError, match="support_windows must be an integer in"):
        FinetuneConfig(support_windows=0)
    with pytest.raises(InvalidInputError, match="state_noise must be in"):
        FinetuneConfig(state_noise=-0.1)
    with pytest.raises(InvalidInputError, match="lora_rank must be a positive integer"):
        FinetuneConfig(lora_rank=0)
    with pytest.raises(InvalidInputError, match="lora_rank must be at most the backbone's hidden size 32"):
        finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(lora_rank=64))


def test_backbone_save_load_round_trip(tiny_backbone, tmp_path):
    tiny_backbone.embodiments = {"pendulum": SeenEmbodiment(0, (1,), {"scale": [[1.0, 1.0, 2.0]]}, "emb-1")}
    digest = tiny_backbone.save(tmp_path / "bb")
    loaded = Backbone.load(tmp_path / "bb")
    assert loaded.hash == digest and loaded.embodiments == tiny_backbone.embodiments
    for k, v in tiny_backbone.model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[k], v)


def test_selection_keeps_the_best_snapshot_and_records_the_curve(tiny_backbone):
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=20)
    scores = iter([1.0, 5.0, 2.0])
    config = FinetuneConfig(steps=3, batch_size=1, select_every=1)
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, config, select=lambda a: next(scores))
    metrics = adapter.metadata["metrics"]
    assert metrics["selected_step"] == 2 and metrics["curve"] == [(1, 1.0), (2, 5.0), (3, 2.0)]


def test_selection_chooses_the_matching_temperature_and_serving_uses_it(tiny_backbone, tmp_path):
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=20)
    scored = []

    def select(adapter: Adapter) -> float:  # the selection states favour temperature 2
        scored.append(adapter.matching_temperature)
        return -abs(adapter.matching_temperature - 2.0)

    config = FinetuneConfig(steps=2, batch_size=1, select_every=1, temperatures=(1.0, 2.0, 3.0))
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, config, select=select)
    assert scored == [1.0, 1.0, 1.0, 2.0, 3.0]  # both snapshots at the first, then the kept one at each
    assert adapter.matching_temperature == 2.0
    assert adapter.metadata["metrics"]["temperature_scores"] == {"1.0": -1.0, "2.0": -0.0, "3.0": -1.0}
    adapter.save(tmp_path / "a.safetensors")
    loaded = Adapter.load(tmp_path / "a.safetensors")
    assert loaded.matching_temperature == 2.0
    served = AdapterRuntime(tiny_backbone, loaded, env.spec, demos).cache.keys
    plain = AdapterRuntime(tiny_backbone, dataclasses.replace(loaded, metadata={
        **loaded.metadata, "matching_temperature": 1.0}), env.spec, demos).cache.keys  # fmt: skip
    torch.testing.assert_close(served, 2.0 * plain)

    with pytest.raises(InvalidInputError, match="need a selector"):
        finetune(tiny_backbone, env.spec, demos, env.name, config)
    for bad in ((), (1.0, 1.0), (0.0,), (float("inf"),)):
        with pytest.raises(InvalidInputError, match="temperatures must be distinct positive numbers"):
            FinetuneConfig(temperatures=bad)
    for bad in (0, -2.0, "2", True):
        with pytest.raises(InvalidDataError, match="matching_temperature must be a positive number"):
            AdapterRuntime(tiny_backbone, dataclasses.replace(loaded, metadata={
                **loaded.metadata, "matching_temperature": bad}), env.spec, demos)  # fmt: skip


def test_selection_chooses_the_action_gain_after_the_temperature_and_serving_uses_it(tiny_backbone, tmp_path):
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=20)
    scored = []

    def select(adapter: Adapter) -> float:  # the selection states favour temperature 3, then gain 1.5
        scored.append((adapter.matching_temperature, adapter.action_gain))
        return -abs(adapter.matching_temperature - 3.0) - abs(adapter.action_gain - 1.5)

    config = FinetuneConfig(steps=1, batch_size=1, select_every=1, temperatures=(1.0, 3.0),
                            action_gains=(1.0, 1.5, 2.0))  # fmt: skip
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, config, select=select)
    assert scored == [(1.0, 1.0), (1.0, 1.0), (3.0, 1.0), (3.0, 1.0), (3.0, 1.5), (3.0, 2.0)]
    assert (adapter.matching_temperature, adapter.action_gain) == (3.0, 1.5)
    assert adapter.metadata["metrics"]["action_gain_scores"] == {"1.0": -0.5, "1.5": -0.0, "2.0": -0.5}
    adapter.save(tmp_path / "a.safetensors")
    loaded = Adapter.load(tmp_path / "a.safetensors")
    assert loaded.action_gain == 1.5

    def first_actions(adapter: Adapter) -> np.ndarray:
        policy = AdapterRuntime(tiny_backbone, adapter, env.spec, demos).new_policy()
        obs = env.reset(seed=3)
        return np.stack([policy.act(obs.qpos, obs.qvel, obs.extras) for _ in range(3)])

    plain = first_actions(dataclasses.replace(loaded, metadata={**loaded.metadata, "action_gain": 1.0}))
    # The gain multiplies the head's output before its tanh (pendulum: one actuator, range [-1, 1]).
    np.testing.assert_allclose(first_actions(loaded), np.tanh(1.5 * np.arctanh(plain)), rtol=1e-4, atol=1e-5)

    for bad in ((), (2.0, 2.0), (-1.0,), (float("nan"),)):
        with pytest.raises(InvalidInputError, match="action_gains must be distinct positive numbers"):
            FinetuneConfig(action_gains=bad)
    with pytest.raises(InvalidInputError, match="need a selector"):
        finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=1, action_gains=(1.0, 2.0)))
    for bad in (0, "2", False):
        with pytest.raises(InvalidDataError, match="action_gain must be a positive number"):
            AdapterRuntime(tiny_backbone, dataclasses.replace(loaded, metadata={
                **loaded.metadata, "action_gain": bad}), env.spec, demos)  # fmt: skip


def test_an_adapter_of_a_lower_rank_trains_and_serves(tiny_backbone, tmp_path):
    env, demos = rollout_demos("reacher_four-easy", count=3)
    rank = tiny_backbone.config.lora_rank // 2
    adapter = finetune(tiny_backbone, env.spec, demos, env.name, FinetuneConfig(steps=3, batch_size=2,
                       lora_rank=rank))  # fmt: skip
    assert adapter.metadata["lora_rank"] == rank
    assert adapter.tensors["task.f_m.blocks.0.fc1.lora_b"].shape == (1, rank, 4 * tiny_backbone.config.hidden)
    adapter.save(tmp_path / "a.safetensors")
    loaded = Adapter.load(tmp_path / "a.safetensors")
    policy = AdapterRuntime(tiny_backbone, loaded, env.spec, demos).new_policy()
    obs = env.reset(seed=3)
    assert policy.act(obs.qpos, obs.qvel, obs.extras).shape == (env.spec.nu,)
    for bad in (None, 0, "2", True):
        with pytest.raises(InvalidDataError, match="lora_rank must be a positive integer"):
            AdapterRuntime(tiny_backbone, dataclasses.replace(loaded, metadata={
                **loaded.metadata, "lora_rank": bad}), env.spec, demos)  # fmt: skip


def test_finetune_repeats_exactly_whatever_ran_before_it():
    # Dropout on: its draws come from torch's global generator, which other work in the process moves.
    config = ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, dropout=0.3, drop_path=0.1,
                         n_embodiment_slots=2, n_task_slots=2)  # fmt: skip
    backbone = Backbone.random(config)
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=30)
    settings = FinetuneConfig(steps=4, batch_size=2, bf16=False, dropout=True)
    first = finetune(backbone, env.spec, demos, env.name, settings)
    torch.rand(1000)
    second = finetune(backbone, env.spec, demos, env.name, settings)
    assert first.tensors.keys() == second.tensors.keys()
    for name, tensor in first.tensors.items():
        assert torch.equal(tensor, second.tensors[name]), name


def test_finetune_without_dropout_trains_the_network_that_serves():
    noisy_config = ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, dropout=0.3, drop_path=0.3,
                               n_embodiment_slots=2, n_task_slots=2)  # fmt: skip
    noisy = Backbone.random(noisy_config)
    quiet = Backbone.random(dataclasses.replace(noisy_config, dropout=0.0, drop_path=0.0))  # same weights
    env, demos = rollout_demos("pendulum-swingup", count=2, steps=30)
    config = FinetuneConfig(steps=4, batch_size=2, bf16=False)
    off = finetune(noisy, env.spec, demos, env.name, config)
    reference = finetune(quiet, env.spec, demos, env.name, dataclasses.replace(config, dropout=True))
    on = finetune(noisy, env.spec, demos, env.name, dataclasses.replace(config, dropout=True))
    assert all(torch.equal(off.tensors[name], reference.tensors[name]) for name in off.tensors)
    assert not all(torch.equal(off.tensors[name], on.tensors[name]) for name in off.tensors)
