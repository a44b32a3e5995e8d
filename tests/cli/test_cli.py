"""Subprocess smoke runs of the CLI, exactly as a user types them."""

import json
import subprocess
import sys
from pathlib import Path

from support.robots import reacher


def metacontroller(*args: str) -> subprocess.CompletedProcess:
    # The console script that `pip install` put beside this interpreter: the entry point users run.
    command = [str(Path(sys.executable).with_name("metacontroller")), *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=120)


def test_help_lists_commands():
    out = metacontroller("--help")
    assert out.returncode == 0 and "quickstart" in out.stdout


def test_unknown_command_fails_with_usage():
    out = metacontroller("nope")
    assert out.returncode == 2 and "unknown command 'nope'" in out.stderr


def test_invalid_flags_fail_with_the_reason_not_a_traceback():
    out = metacontroller("table1", "--state-noise", "0", "0.1", "--select-every", "0")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "metacontroller table1: error: several state_noise levels need select_every > 0" in out.stderr
    out = metacontroller("table1", "--lora-rank", "0")
    assert out.returncode == 2 and "table1: error: lora_rank must be a positive integer" in out.stderr
    out = metacontroller("evaluate", "--adapter", "a.safetensors", "--temperature", "0")
    assert out.returncode == 1 and "--temperature must be a positive number, got 0.0" in out.stderr
    out = metacontroller("evaluate", "--adapter", "a.safetensors", "--action-gain", "-1")
    assert out.returncode == 1 and "--action-gain must be a positive number, got -1.0" in out.stderr
    out = metacontroller("table1", "--action-gains", "1", "2", "--select-every", "0")
    assert out.returncode == 2 and "table1: error: several action_gains need select_every > 0" in out.stderr


def test_suite_list_json():
    out = metacontroller("suite", "list", "--json")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert len(rows) == 39
    assert {"task": "wolf-run", "embodiment": "wolf", "split": "test", "tokens": 15} in rows


def test_embodiment_inspect(tmp_path):
    path = tmp_path / "reacher5.xml"
    path.write_text(reacher(5))
    out = metacontroller("embodiment", "inspect", str(path), "--json", "--extras-dim", "2")
    assert out.returncode == 0, out.stderr
    spec = json.loads(out.stdout)
    assert len(spec["tokens"]) == 6 and spec["nu"] == 5


def test_embodiment_inspect_bad_file(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text("<mujoco><worldbody>")
    out = metacontroller("embodiment", "inspect", str(path))
    assert out.returncode == 1 and "not well-formed XML" in out.stderr


def test_data_summary_writes_the_score_table(tmp_path):
    from support.demos import write_dataset

    write_dataset(tmp_path, "cartpole-swingup", count=2)  # return 0: far below the 850 reference
    write_dataset(tmp_path, "ball_in_cup-spin", count=2)  # a custom task: no reference, never flagged
    out = metacontroller("data", "summary", "--write", "--root", str(tmp_path))
    assert out.returncode == 0, out.stderr
    rows = {r["task"]: r for r in json.loads((tmp_path / "scores.json").read_text())}
    assert len(rows) == 39 and rows["cartpole-swingup"]["trajectories"] == 2
    assert rows["cartpole-swingup"]["weak"] and rows["cartpole-swingup"]["reference_return"] == 850
    assert not rows["ball_in_cup-spin"]["weak"] and rows["ball_in_cup-spin"]["reference_return"] is None
    table = (tmp_path / "SCORES.md").read_text()
    assert "| cartpole-swingup | train | 2 | random | **" in table and "(weak)" in table


def test_datagen_order_puts_held_out_robots_training_tasks_first():
    from metacontroller.model.suite import TASKS
    from metacontroller.service.cli.datagen import _order

    order = _order(list(TASKS))
    assert order.index("reacher_four-easy") < order.index("acrobot-swingup") < order.index("wolf-run")
    assert max(order.index(t) for t in TASKS if t.startswith("walker-") and TASKS[t].split == "train") < min(
        order.index(t) for t in TASKS if t.startswith("cheetah-"))
