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
