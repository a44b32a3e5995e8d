"""Tiny end-to-end generation runs: each expert kind writes valid, resumable trajectories."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from metacontroller.model.data.store import TaskDataset
from metacontroller.model.experts.episode import expert_episode
from metacontroller.model.suite import embodiment_spec

TASK = "reacher_four-easy"


@pytest.mark.parametrize("kind", ["mppi", "cem"])
def test_expert_episode_records_what_it_did(kind: str) -> None:
    trajectory = expert_episode(TASK, index=0, kind=kind, steps=6)
    assert trajectory.meta.expert == kind and trajectory.meta.steps == 6 and len(trajectory) == 6
    assert trajectory.meta.episode_return == pytest.approx(float(trajectory.reward.sum()))
    assert trajectory.qpos.shape == (6, embodiment_spec("reacher_four").nq)


def _cli(*args: str) -> str:
    entry = "import sys; from metacontroller.service.cli import main; sys.exit(main())"
    result = subprocess.run([sys.executable, "-c", entry, *args],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_datagen_cli_resumes_and_summary_reports(tmp_path: Path) -> None:
    common = ["--task", "pendulum-spin", "--steps", "8", "--workers", "1", "--root", str(tmp_path)]
    _cli("datagen", *common, "--episodes", "2", "--expert", "cem")
    out = _cli("datagen", *common, "--episodes", "3")
    assert "1 trajectories to generate" in out  # the first two were kept
    assert TaskDataset("pendulum-spin", tmp_path).indices == [0, 1, 2]
    rows = {r["task"]: r for r in json.loads(_cli("data", "summary", "--json", "--root", str(tmp_path)))}
    row = rows["pendulum-spin"]
    assert row["trajectories"] == 3 and row["steps"] == 24 and row["experts"] == ["cem", "mppi"]
    assert rows["walker-walk"]["trajectories"] == 0


def test_datagen_all_excludes_tasks_and_embodiments(tmp_path: Path) -> None:
    from metacontroller.model.suite import EMBODIMENTS

    others = [e for e in EMBODIMENTS if e != "pendulum"]
    out = _cli("datagen", "--all", "--exclude", *others, "pendulum-spin", "--episodes", "1", "--steps", "2",
               "--workers", "1", "--root", str(tmp_path))  # fmt: skip
    assert "1 trajectories to generate" in out
    assert TaskDataset("pendulum-swingup", tmp_path).indices == [0]
    assert not TaskDataset("pendulum-spin", tmp_path)
