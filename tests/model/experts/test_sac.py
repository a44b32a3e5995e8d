"""SAC expert at a toy budget: trains, resumes from its checkpoint, exports, generates a valid trajectory."""

import json
from pathlib import Path

import numpy as np
import pytest

from metacontroller.model.data.store import TaskDataset
from metacontroller.model.data.validate import validate
from metacontroller.model.experts import policies
from metacontroller.model.experts.configs import DEFAULT_KIND, default_episodes, default_kind
from metacontroller.model.experts.episode import expert_episode
from metacontroller.model.experts.sac import POTENTIALS, SacConfig, kept_qpos, train
from metacontroller.model.suite import EPISODE_STEPS, TASKS, TaskEnv, embodiment_spec

TASK = "pendulum-spin"
TINY = SacConfig(hidden=16, batch=8, buffer=2000, random_steps=EPISODE_STEPS - 20,
                 eval_every=EPISODE_STEPS // 2, eval_episodes=1, checkpoint_minutes=0.0)  # fmt: skip


def test_hopper_policy_does_not_see_its_root_x() -> None:
    assert kept_qpos("hopper").tolist() == [1, 2, 3, 4, 5, 6]


def test_sac_trains_resumes_exports_and_generates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = tmp_path / "run"
    assert train(TASK, run, TINY, hours=1, max_steps=EPISODE_STEPS) == EPISODE_STEPS  # 20 updates
    assert (run / "checkpoint.pt").exists()
    with open(run / "progress.jsonl", "a") as f:  # as a run killed after its checkpoint leaves it
        f.write(json.dumps({"step": 750}) + "\n")
    assert train(TASK, run, TINY, hours=1, max_steps=2 * EPISODE_STEPS) == 2 * EPISODE_STEPS  # resumed
    progress = [json.loads(line) for line in (run / "progress.jsonl").read_text().splitlines()]
    assert [p["step"] for p in progress] == [250, 500, 750, 1000]
    assert all(np.isfinite(p["losses/critic"]) for p in progress[1:])

    path = policies.export(TASK, run, tmp_path / "policies")
    assert path.stat().st_size < 100_000
    monkeypatch.setattr(policies, "POLICY_DIR", tmp_path / "policies")
    env = TaskEnv(TASK)
    env.reset(seed=3)
    expert = policies.SacExpert(env, stage=0)
    low, high = env.action_bounds()
    assert np.all((low <= expert.act(env)) & (expert.act(env) <= high))

    trajectory = expert_episode(TASK, index=0, kind="sac", steps=5)
    validate(trajectory, embodiment_spec("pendulum"), TASK)
    assert trajectory.meta.expert == "sac" and trajectory.meta.planner["policy"] == path.name


def test_a_checkpoint_of_another_config_is_refused(tmp_path: Path) -> None:
    train(TASK, tmp_path, TINY, hours=1, max_steps=1)
    with pytest.raises(ValueError, match="trained with"):
        train(TASK, tmp_path, SacConfig(hidden=8), hours=1, max_steps=1)


def test_shaping_potential_is_the_hopper_rise_and_needs_one(tmp_path: Path) -> None:
    env = TaskEnv("hopper-hop")
    env.reset(seed=14)  # starts upright, torso-over-foot 0.95 m
    assert POTENTIALS["hopper"](env) == 1.0
    env.reset(seed=4)  # starts upside down
    assert POTENTIALS["hopper"](env) == 0.0
    with pytest.raises(ValueError, match="no potential for pendulum"):
        train(TASK, tmp_path, SacConfig(shaping=1.0), hours=0)


def test_a_tasks_expert_kind_overrides_its_robots() -> None:
    overrides = {task: kind for task, kind in DEFAULT_KIND.items()
                 if task in TASKS and kind != DEFAULT_KIND.get(TASKS[task].embodiment)}  # fmt: skip
    assert overrides  # e.g. walker lie-down: CEM on a SAC robot
    assert all(default_kind(task) == kind for task, kind in overrides.items())


def test_every_task_whose_expert_is_sac_has_its_policy_committed() -> None:
    sac_tasks = [task for task in TASKS if default_kind(task) == "sac"]
    missing = [task for task in sac_tasks if policies.read_policy_meta(task) is None]
    assert not missing, f"datagen would fail: no model/experts/policies/<task>.safetensors for {missing}"


def test_every_committed_dataset_holds_datagens_default_count() -> None:
    """`metacontroller datagen --all` on an empty folder regenerates as many trajectories as are committed."""
    counts = {task: len(TaskDataset(task, check=False).indices) for task in TASKS}
    expected = {task: default_episodes(task, default_kind(task)) for task in TASKS}
    assert counts == expected
    assert (expected["walker-walk"], expected["walker-lie_down"], expected["hopper-hop"]) == (45, 30, 15)
