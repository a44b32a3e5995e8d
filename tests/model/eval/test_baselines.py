"""The Table-1 baselines: tiny trainings on random-action demos, then a few closed-loop steps in the env."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from support.demos import rollout_demos, write_dataset

from metacontroller.model.eval.baselines import FSDTConfig, finetune_metamorph, train_fsdt
from metacontroller.model.nn.bc import bc_loss
from metacontroller.model.nn.metamorph import MetaMorph, MetaMorphConfig
from metacontroller.model.train.loop import FitConfig
from metacontroller.model.train.metamorph import MetaMorphCheckpoint, MetaMorphTrainConfig, meta_train

TINY_FSDT = FSDTConfig(hidden=32, heads=2, blocks=1, history=4, dropout=0.0)
TRAIN_TASKS = ("pendulum-swingup", "reacher-hard")


@pytest.fixture(scope="module")
def unseen():
    """An embodiment MetaMorph never sees in meta-training (a held-out one)."""
    return rollout_demos("reacher_four-easy", count=3, steps=30)


@pytest.fixture(scope="module")
def metamorph(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets")
    for task in TRAIN_TASKS:
        write_dataset(root, task, count=3)
    config = MetaMorphTrainConfig(run_dir=root.parent / "metamorph", steps=3, batch_size=2, hidden=32,
                                  heads=2, blocks=1, dropout=0.0, warmup=1, checkpoint_every=2, log_every=1,
                                  datasets=root, tasks=TRAIN_TASKS, threads=1)  # fmt: skip
    return config, meta_train(config)


def drive(env, controller, steps: int = 12) -> None:
    controller.start(1)
    obs = env.reset(seed=7)
    low, high = env.action_bounds()
    for _ in range(steps):
        (action,) = controller.act_all([obs])
        assert action.shape == (env.spec.nu,) and np.all((low <= action) & (action <= high))
        obs, _ = env.step(action)


def assert_lockstep_rows_match_single_episodes(env, controller, steps: int = 5) -> None:
    """Episodes stepped together get the actions each would get alone."""
    seeds = (3, 4)
    trajectories = []
    for seed in seeds:  # each episode's own states, driven by the controller alone
        controller.start(1)
        obs, states, actions = env.reset(seed=seed), [], []
        for _ in range(steps):
            states.append(obs)
            (action,) = controller.act_all([obs])
            actions.append(action)
            obs, _ = env.step(action)
        trajectories.append((states, np.stack(actions)))
    controller.start(len(seeds))
    together = np.stack([controller.act_all([states[t] for states, _ in trajectories]) for t in range(steps)])
    for k, (_, alone) in enumerate(trajectories):
        np.testing.assert_allclose(together[:, k], alone, atol=1e-5)


def test_loss_counts_only_actuated_tokens_of_valid_steps():
    pred, target = torch.zeros(1, 1, 2, 3), torch.ones(1, 1, 2, 3)
    valid = torch.tensor([[[True, False]]])
    actuated = torch.tensor([[True, False, True]])
    pred[0, 0, 0, 1] = pred[0, 0, 1] = 1e3  # an unactuated token and an invalid step: ignored
    assert bc_loss(pred, target, valid, actuated).item() == pytest.approx(1.0)


def test_fsdt_learns_keeps_the_selected_snapshot_and_acts(unseen):
    env, demos = unseen
    events, snapshots = [], []
    scores = iter([1.0, 3.0, 2.0])

    def select(controller) -> float:
        snapshots.append({k: v.clone() for k, v in controller.model.state_dict().items()})
        return next(scores)

    config = FitConfig(steps=15, batch_size=4, learning_rate=3e-3, select_every=5, event_every=5)
    controller, metrics = train_fsdt(env.spec, demos, TINY_FSDT, config, select=select,
                                     on_event=events.append)
    losses = [e["loss"] for e in events if "loss" in e]
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert metrics["selected_step"] == 10 and [step for step, _ in metrics["curve"]] == [5, 10, 15]
    for k, v in controller.model.state_dict().items():
        assert torch.equal(v, snapshots[1][k]), f"{k} is not the selected snapshot's"
    drive(env, controller, steps=6)
    assert len(controller.window) == TINY_FSDT.history
    controller.start(2)
    assert not controller.window
    assert_lockstep_rows_match_single_episodes(env, controller)


def test_fsdt_is_causal_in_time(unseen):
    env, demos = unseen
    controller, _ = train_fsdt(env.spec, demos, TINY_FSDT, FitConfig(steps=1, batch_size=1))
    states = torch.randn(1, 1, 4, env.spec.num_tokens, 3)
    later = states.clone()
    later[:, :, 2:] = torch.randn_like(later[:, :, 2:])
    with torch.no_grad():
        assert torch.allclose(controller.model(states)[:, :, :2], controller.model(later)[:, :, :2])


def test_metamorph_attends_within_each_packed_instance_only():
    torch.manual_seed(0)
    model = MetaMorph(MetaMorphConfig(hidden=32, heads=2, blocks=1, dropout=0.0)).eval()
    layout = (torch.tensor([[1, 1, 1, 1, -1]]), torch.tensor([[True, True, True, False, False]]),
              torch.tensor([[0, 1, 0, 1, 0]]), torch.tensor([[0, 0, 1, 1, -1]]))  # fmt: skip
    states = torch.randn(1, 2, 5, 3)
    other = states.clone()
    other[:, :, 2:] = torch.randn_like(other[:, :, 2:])  # the second instance and the padding
    with torch.no_grad():
        out, changed = model(states, *layout), model(other, *layout)
    assert out.shape == (1, 2, 5) and torch.allclose(out[..., :2], changed[..., :2])
    assert not torch.allclose(out[..., 2:4], changed[..., 2:4])


def test_metamorph_meta_trains_saves_loads_and_resumes(metamorph):
    config, checkpoint = metamorph
    loaded = MetaMorphCheckpoint.load(config.run_dir / "model")
    for k, v in checkpoint.model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[k], v)
    assert set(loaded.normalizers) == {"pendulum", "reacher"} and loaded.info["tasks"] == sorted(TRAIN_TASKS)
    events = []
    resumed = meta_train(replace(config, steps=5), on_event=events.append)
    assert [e["step"] for e in events] == [4, 5] and resumed.info["metrics"]["steps"] == 5


def test_metamorph_model_saved_in_half_precision_loads_as_float32(metamorph, tmp_path):
    _, checkpoint = metamorph
    checkpoint.save(tmp_path / "half", half=True)
    checkpoint.save(tmp_path / "full")
    size = {name: (tmp_path / name / "model.safetensors").stat().st_size for name in ("half", "full")}
    assert size["half"] < 0.6 * size["full"]
    loaded = MetaMorphCheckpoint.load(tmp_path / "half")
    for k, v in checkpoint.model.state_dict().items():
        assert loaded.model.state_dict()[k].dtype == v.dtype
        assert torch.equal(loaded.model.state_dict()[k], v.half().to(v.dtype)), k


def test_metamorph_meta_training_starts_from_an_init_model(metamorph, tmp_path):
    config, _ = metamorph
    init = MetaMorphCheckpoint.load(config.run_dir / "model")
    # A near-zero learning rate: the one step leaves the weights where `init` put them.
    started = meta_train(replace(config, run_dir=tmp_path / "next", init=config.run_dir / "model", steps=1,
                                 learning_rate=1e-9))  # fmt: skip
    for k, v in init.model.state_dict().items():
        assert torch.allclose(started.model.state_dict()[k], v, atol=1e-6), k


@pytest.mark.parametrize("mode", ["full", "head"])
def test_metamorph_finetunes_on_an_unseen_robot_and_acts(metamorph, unseen, mode):
    _, checkpoint = metamorph
    env, demos = unseen
    before = {k: v.clone() for k, v in checkpoint.model.state_dict().items()}
    controller, metrics = finetune_metamorph(checkpoint, env.spec, demos, FitConfig(steps=2, batch_size=2),
                                             mode=mode)  # fmt: skip
    for k, v in checkpoint.model.state_dict().items():
        assert torch.equal(v, before[k]), "fine-tuning must not touch the meta-trained model"
    after = controller.model.state_dict()
    trunk_moved = any(not torch.equal(after[k], before[k]) for k in before if k.startswith("trunk."))
    assert not torch.equal(after["head.weight"], before["head.weight"]) and trunk_moved == (mode == "full")
    assert metrics["mode"] == mode
    drive(env, controller)
    assert_lockstep_rows_match_single_episodes(env, controller)


def test_metamorph_keeps_a_seen_robots_normalizer(metamorph):
    _, checkpoint = metamorph
    env, demos = rollout_demos("reacher-hard", count=2, steps=20)
    controller, _ = finetune_metamorph(checkpoint, env.spec, demos, FitConfig(steps=1, batch_size=1))
    assert controller.normalizer.to_dict() == checkpoint.normalizers["reacher"]
