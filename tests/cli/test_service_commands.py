"""Subprocess smoke runs of `metacontroller quickstart` and `metacontroller bench` at tiny budgets: each
starts a real server (a child process on loopback), fine-tunes on the committed demos and streams actions."""

import json
import subprocess
import sys
from pathlib import Path


def metacontroller(*args: str) -> subprocess.CompletedProcess:
    command = [str(Path(sys.executable).with_name("metacontroller")), *args]
    # Well under a minute on 2 busy cores; the generous limit only keeps a slow CI box from flaking.
    return subprocess.run(command, capture_output=True, text=True, timeout=150)


def test_quickstart_tiny():
    out = metacontroller("quickstart", "--steps", "2", "--episodes", "1", "--max-steps", "50")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "registered hopper" in out.stdout and "uploaded 5 demonstrations" in out.stdout
    assert "50 steps, return" in out.stdout and "normalized score" in out.stdout
    assert "client round trip p50" in out.stdout and "server model time" in out.stdout
    assert "succeeded" in out.stderr  # the job's progress bar ends with its status


def test_quickstart_unknown_task():
    out = metacontroller("quickstart", "--task", "nope-nope")
    assert out.returncode == 2 and "unknown task" in out.stderr


def test_bench_tiny(tmp_path):
    output = tmp_path / "bench.json"
    out = metacontroller("bench", "--steps", "20", "--sessions", "2", "--session-steps", "10",
                         "--rest-steps", "10", "--warmup", "2", "--finetune-steps", "2",
                         "--output", str(output))  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    assert "| gRPC, 2 sessions at 50 Hz | 20 |" in out.stdout
    results = json.loads(output.read_text())
    assert results["grpc_1"]["steps"] == 20 and results["rest_1"]["steps"] == 10
    assert results["grpc_1"]["round_trip_ms"]["p50"] >= results["grpc_1"]["server_ms"]["p50"] > 0
    assert len(results["grpc_concurrent"]["per_session"]) == 2
    assert results["finetune"]["steps"] == 2 and results["finetune"]["wall_seconds"] > 0
    assert results["machine"]["cpus"] >= 1
