import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.demos import write_dataset

from metacontroller.model.data.catalog import Catalog
from metacontroller.model.data.episodes import EpisodeShape
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.suite import embodiment_spec
from metacontroller.model.train.meta import CALIBRATION_STEPS, MetaDataset, TrainConfig, learning_rate, train
from metacontroller.model.weights import Backbone

TASKS = ("pendulum-swingup", "cartpole-balance", "reacher-hard")


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("datasets")
    for task in TASKS:
        write_dataset(root, task, count=3)
    return root


def tiny(tmp_path: Path, datasets: Path, **overrides) -> TrainConfig:
    values = dict(run_dir=tmp_path / "run", steps=4, batch_size=3, hidden=32, heads=2, blocks=1, lora_rank=4,
                  warmup=2, checkpoint_every=2, log_every=2, datasets=datasets, tasks=TASKS,
                  threads=1)  # fmt: skip
    return TrainConfig(**{**values, **overrides})


def test_schedule_warms_up_then_decays_to_zero():
    config = TrainConfig(steps=100, warmup=10, learning_rate=1.0)
    assert learning_rate(0, config) == pytest.approx(0.1)
    assert learning_rate(9, config) == pytest.approx(1.0)
    assert learning_rate(55, config) < learning_rate(20, config)
    assert learning_rate(100, config) == 0.0


@pytest.mark.parametrize(
    ("name", "value"), [("negate_actions", 1.5), ("any_task", -0.1), ("state_noise", 11.0)]
)
def test_config_rejects_out_of_range_settings(name, value):
    with pytest.raises(InvalidInputError, match=name):
        TrainConfig(**{name: value})


def test_train_exports_a_loadable_backbone_and_resumes(tmp_path, datasets):
    config = tiny(tmp_path, datasets, export=tmp_path / "export", negate_actions=0.5, state_noise=0.05)
    backbone = train(config)
    assert sorted(backbone.tasks) == sorted(TASKS) and set(backbone.embodiments) == {
        "pendulum",
        "cartpole",
        "reacher",
    }
    loaded = Backbone.load(tmp_path / "export")
    assert loaded.hash == backbone.hash and loaded.info["dataset_hash"].startswith("sha256-")
    assert {name: e.id for name, e in loaded.embodiments.items()} == {
        name: embodiment_spec(name).id for name in ("pendulum", "cartpole", "reacher")
    }
    assert loaded.info["train_config"]["negate_actions"] == "0.5"
    assert loaded.info["train_config"]["state_noise"] == "0.05"
    rows = list(csv.DictReader((tmp_path / "run" / "metrics.csv").open()))
    assert [int(r["step"]) for r in rows] == [2, 4]
    # A second run with more steps resumes from the checkpoint instead of starting over, and drops what a
    # run killed after that checkpoint logged.
    with (tmp_path / "run" / "metrics.csv").open("a") as f:
        f.write("5,0.1,1e-3,1.0,1.0\n")
    train(tiny(tmp_path, datasets, steps=6))
    rows = list(csv.DictReader((tmp_path / "run" / "metrics.csv").open()))
    assert [int(r["step"]) for r in rows] == [2, 4, 6]


@pytest.mark.slow
def test_torchrun_two_gloo_processes(tmp_path, datasets):
    script = Path(sys.executable).with_name("metacontroller")
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
               str(script), "train", "--run-dir", str(tmp_path / "ddp"), "--steps", "2", "--batch-size", "2",
               "--hidden", "32", "--heads", "2", "--blocks", "1", "--lora-rank", "4", "--warmup", "1",
               "--datasets", str(datasets), "--threads", "1", "--tasks", *TASKS]  # fmt: skip
    out = subprocess.run(
        command, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert Backbone.load(tmp_path / "ddp" / "backbone").info["steps"] == 2


def test_a_catalog_file_reads_the_datasets_as_the_suite_does(tmp_path, datasets):
    Catalog.from_suite().save(tmp_path / "catalog.json.gz")
    data = MetaDataset.load(TASKS, datasets)
    again = MetaDataset.load(TASKS, datasets, tmp_path / "catalog.json.gz")
    assert again.task_names == data.task_names and again.normalizers == data.normalizers
    assert again.embodiment_ids == data.embodiment_ids and again.digest == data.digest
    for a, b in zip(again.tasks, data.tasks, strict=True):
        assert all(np.array_equal(x, y) for x, y in zip(a.states, b.states, strict=True))
        assert (a.kind_ids == b.kind_ids).all() and a.stages == b.stages


def test_default_tasks_leave_out_planner_demos_that_cannot_be_imitated(tmp_path):
    write_dataset(tmp_path, "pendulum-swingup", count=2)
    write_dataset(tmp_path, "cartpole-balance", count=2, expert="cem")
    assert MetaDataset.load(root=tmp_path).task_names == ["pendulum-swingup"]
    named = MetaDataset.load(("pendulum-swingup", "cartpole-balance"), tmp_path)
    assert named.task_names == ["cartpole-balance", "pendulum-swingup"]


def test_sampling_workers_feed_the_training_step(tmp_path, datasets):
    backbone = train(tiny(tmp_path, datasets, steps=3, loader_workers=2))
    with (tmp_path / "run" / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert backbone.info["steps"] == 3 and [r["step"] for r in rows] == ["2", "3"]
    assert all(np.isfinite(float(r["loss"])) for r in rows)


class StepClock:
    """A clock that advances a fixed tick per reading, so a run's pace is the same on a busy machine."""

    def __init__(self, tick: float) -> None:
        self.now, self.tick = 0.0, tick

    def read(self) -> float:
        self.now += self.tick
        return self.now

    monotonic = perf_counter = read


def test_the_schedule_can_be_fitted_to_max_minutes(tmp_path, datasets, monkeypatch):
    monkeypatch.setattr("metacontroller.model.train.meta.time", StepClock(tick=0.01))
    backbone = train(tiny(tmp_path, datasets, fit_to_minutes=True, max_minutes=0.1, log_every=1,
                          checkpoint_every=10**6))  # fmt: skip
    with (tmp_path / "run" / "metrics.csv").open() as f:
        rates = [float(row["lr"]) for row in csv.DictReader(f)]
    # Counted from the calibration steps' pace, the total fits in the 6 s and the decay ends with the run.
    assert backbone.info["steps"] == len(rates) > CALIBRATION_STEPS + 1
    assert max(rates) == pytest.approx(TrainConfig().learning_rate) and rates[-1] < 0.02 * max(rates)
    with pytest.raises(InvalidInputError, match="fit_to_minutes needs max_minutes > 0"):
        TrainConfig(fit_to_minutes=True)


def test_max_minutes_stops_and_checkpoints(tmp_path, datasets):
    backbone = train(tiny(tmp_path, datasets, steps=1000, max_minutes=1e-9))
    assert backbone.info["steps"] == 0 and (tmp_path / "run" / "checkpoint.pt").exists()


def test_a_run_stopped_between_log_steps_logs_its_last_steps(tmp_path, datasets, monkeypatch):
    monkeypatch.setattr("metacontroller.model.train.meta.time", StepClock(tick=0.05))
    backbone = train(tiny(tmp_path, datasets, steps=10**6, log_every=10**6, max_minutes=0.03))
    with (tmp_path / "run" / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1 and int(rows[0]["step"]) == backbone.info["steps"] > 0


def test_init_matches_slots_by_name_when_the_task_set_grows(tmp_path, datasets):
    import torch

    from metacontroller.model.nn.adapters import adaptive_parameters

    first = train(tiny(tmp_path, datasets, tasks=TASKS[:2], run_dir=tmp_path / "a", steps=2))
    first.save(tmp_path / "first")
    grown = train(tiny(tmp_path, datasets, run_dir=tmp_path / "b", steps=0, init=tmp_path / "first"))
    assert set(grown.tasks) == set(TASKS) and set(first.tasks) == set(TASKS[:2])
    old, new = dict(first.model.named_parameters()), dict(grown.model.named_parameters())
    kinds = adaptive_parameters(grown.model)
    for name, param in new.items():
        if name not in kinds:
            assert torch.equal(param, old[name])
        elif kinds[name] == "task":
            for task in TASKS[:2]:
                assert torch.equal(param[grown.tasks[task]], old[name][first.tasks[task]])


def test_embodiment_balance_draws_every_robot_equally_often(tmp_path, datasets):
    root = tmp_path / "datasets"
    for task in (*TASKS, "pendulum-spin"):
        write_dataset(root, task, count=3)
    data = MetaDataset.load((*TASKS, "pendulum-spin"), root)
    shape = EpisodeShape(support=1, query=1, history=10, pack_tokens=1)
    rows = {balance: data.sample(900, shape, np.random.default_rng(0), balance=balance).embodiment
            for balance in ("task", "embodiment")}  # fmt: skip
    pendulum = data.embodiment_names.index("pendulum")
    assert abs(float((rows["task"] == pendulum).float().mean()) - 2 / 4) < 0.05
    assert abs(float((rows["embodiment"] == pendulum).float().mean()) - 1 / 3) < 0.05
    backbone = train(tiny(tmp_path, root, tasks=(*TASKS, "pendulum-spin"), balance="embodiment"))
    assert backbone.info["train_config"]["balance"] == "embodiment"


def test_task_agnostic_slots_train_and_carry_over(tmp_path, datasets):
    import torch

    from metacontroller.model.eval.fewshot import seen_task_adapter
    from metacontroller.model.nn.adapters import adaptive_parameters

    data = MetaDataset.load(TASKS, datasets)
    shape = EpisodeShape(support=1, query=1, history=10, pack_tokens=10)
    batch = data.sample(16, shape, np.random.default_rng(0), any_task=1.0)
    assert torch.equal(batch.task, len(TASKS) + batch.embodiment)

    first = train(tiny(tmp_path, datasets, run_dir=tmp_path / "a", any_task=0.5))
    agnostic = {f"{e}-*" for e in ("pendulum", "cartpole", "reacher")}
    assert set(first.tasks) == set(TASKS) | agnostic and first.config.n_task_slots == len(TASKS) + 3
    first.save(tmp_path / "first")
    again = train(tiny(tmp_path, datasets, run_dir=tmp_path / "b", steps=0, any_task=0.5,
                       init=tmp_path / "first"))  # fmt: skip
    kinds = adaptive_parameters(again.model)
    old = dict(first.model.named_parameters())
    for name, param in again.model.named_parameters():
        if kinds.get(name) == "task":
            for task in agnostic:
                assert torch.equal(param[again.tasks[task]], old[name][first.tasks[task]])

    # A seen task evaluated on its embodiment's task-agnostic slot, the demos saying which task it is.
    adapter, _ = seen_task_adapter(first, "reacher-hard", shots=2, root=datasets, any_task=True)
    for name, kind in kinds.items():
        if kind == "task":
            assert torch.equal(adapter.tensors[f"task.{name}"], old[name][first.tasks["reacher-*"]].detach())
    without = train(tiny(tmp_path, datasets, run_dir=tmp_path / "c", steps=0))
    with pytest.raises(KeyError, match="no task-agnostic slot reacher-"):
        seen_task_adapter(without, "reacher-hard", root=datasets, any_task=True)


def test_a_seen_task_runs_closed_loop_on_its_meta_trained_slots(tmp_path, datasets):
    import torch

    from metacontroller.model.eval.fewshot import evaluate, seen_task_adapter
    from metacontroller.model.nn.adapters import adaptive_parameters

    backbone = train(tiny(tmp_path, datasets, steps=2))
    task = "reacher-hard"
    adapter, demos = seen_task_adapter(backbone, task, shots=2, root=datasets)
    # The best stage of the tiny dataset is its last trajectory (stage = index there).
    assert adapter.metadata["demo_ids"] == [2] and [d.meta.index for d in demos] == [2]
    params = dict(backbone.model.named_parameters())
    slots = {"embodiment": backbone.embodiments["reacher"].slot, "task": backbone.tasks[task]}
    for name, kind in adaptive_parameters(backbone.model).items():
        assert torch.equal(adapter.tensors[f"{kind}.{name}"], params[name][slots[kind]].detach())
    returns = evaluate(backbone, adapter, task, demos, seeds=[0])
    assert len(returns.returns) == 1 and np.isfinite(returns.mean)
    with pytest.raises(KeyError, match="not meta-trained on walker-walk"):
        seen_task_adapter(backbone, "walker-walk", root=datasets)
    with pytest.raises(FileNotFoundError, match="no trajectories of reacher-hard"):
        seen_task_adapter(backbone, task, root=tmp_path / "empty")


def test_both_meta_trainings_run_from_a_catalog_file_without_mujoco(tmp_path, datasets):
    """The lent-GPU path (model/train/gpu_meta.sh): torch there, but none of MuJoCo, dm_control or the
    service's packages; a catalog file stands in for the suite."""
    Catalog.from_suite().save(tmp_path / "catalog.json.gz")
    script = f"""
import sys
for name in ("mujoco", "dm_control", "tyro", "fastapi", "uvicorn", "pydantic", "pydantic_settings"):
    sys.modules[name] = None  # any import of them now fails
from pathlib import Path
from metacontroller.model.train.meta import TrainConfig, train
from metacontroller.model.train.metamorph import MetaMorphTrainConfig, meta_train
catalog, root = Path({str(tmp_path / "catalog.json.gz")!r}), Path({str(tmp_path)!r})
data = dict(catalog=catalog, datasets=Path({str(datasets)!r}), tasks={TASKS!r}, loader_workers=1)
ours = train(TrainConfig(run_dir=root / "ours", steps=2, batch_size=2, hidden=32, heads=2,
                         blocks=1, lora_rank=4, warmup=1, threads=1, **data))
theirs = meta_train(MetaMorphTrainConfig(run_dir=root / "mm", steps=1000, max_minutes=1e-9, batch_size=2,
                                         hidden=32, heads=2, blocks=1, warmup=1, threads=1, **data))
print(ours.info["steps"], theirs.info["metrics"]["steps"], sorted(theirs.normalizers))
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    # MetaMorph stopped at its deadline after one step, and saved both checkpoint and model.
    mm = tmp_path / "mm"
    assert out.stdout.split() == ["2", "1", "['cartpole',", "'pendulum',", "'reacher']"]
    assert (mm / "checkpoint.pt").is_file() and (mm / "model" / "config.json").is_file()
