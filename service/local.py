"""A throwaway local deployment for `quickstart` and `bench`: `metacontroller serve` in a child process on
free loopback ports with its own data directory, and the steps that give it a suite robot to control.

The server runs in its own process, as in production, so the latencies measured against it include the
real transport and no contention with the client's interpreter lock.
"""

import queue
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from metacontroller.model.data.splits import load_splits
from metacontroller.model.data.store import TaskDataset
from metacontroller.model.embodiment.mjcf import compile_mjcf
from metacontroller.model.suite import EMBODIMENTS, TASKS

STARTUP_SECONDS = 180.0
"""Importing torch and loading a backbone on a busy 2-core machine can take a while."""

_SERVE = "import sys; from metacontroller.service.cli import main; sys.exit(main(sys.argv[1:]))"


class LocalServer:
    """`with LocalServer(data_dir) as server:` - started and ready (backbone loaded), stopped on exit."""

    def __init__(self, data_dir: Path, backbone: str | None = None, startup_seconds: float = STARTUP_SECONDS):
        self.data_dir = data_dir
        self.backbone = backbone
        self.startup_seconds = startup_seconds
        self.log_path = data_dir / "server.log"
        self.http_url = ""
        self.grpc_target = ""
        self._process: subprocess.Popen | None = None

    def start(self) -> "LocalServer":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-c", _SERVE, "serve", "--host", "127.0.0.1", "--http-port", "0",
                   "--grpc-port", "0", "--data-dir", str(self.data_dir)]  # fmt: skip
        if self.backbone:
            command += ["--backbone", self.backbone]
        with open(self.log_path, "wb") as log:
            self._process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=log, text=True)
        deadline = time.monotonic() + self.startup_seconds
        line = self._first_line(deadline)
        # serve prints "REST http://HOST:PORT  gRPC HOST:PORT" once both ports are bound.
        parts = line.split()
        if len(parts) != 4 or parts[0] != "REST" or parts[2] != "gRPC":
            self.stop()
            raise RuntimeError(f"unexpected first line from the server: {line!r}{self._log_tail()}")
        self.http_url, self.grpc_target = parts[1], parts[3]
        self._wait_ready(deadline)
        return self

    def _first_line(self, deadline: float) -> str:
        assert self._process is not None and self._process.stdout is not None
        lines: queue.Queue[str] = queue.Queue()
        stdout = self._process.stdout
        threading.Thread(target=lambda: lines.put(stdout.readline()), daemon=True).start()
        try:
            line = lines.get(timeout=max(deadline - time.monotonic(), 0.0))
        except queue.Empty:
            line = ""
        if not line:
            self.stop()
            raise RuntimeError(f"the server did not start{self._log_tail()}")
        return line.strip()

    def _wait_ready(self, deadline: float) -> None:
        """Poll /readyz: 503 while the backbone loads; a load failure is reported as it is."""
        while True:
            try:
                response = httpx.get(f"{self.http_url}/readyz", timeout=5.0)
            except httpx.HTTPError:
                response = None
            if response is not None and response.status_code == 200:
                return
            status = response.json().get("status") if response is not None else "unreachable"
            if status != "loading" or time.monotonic() > deadline or not self.running:
                self.stop()
                raise RuntimeError(f"the server is not ready: {status}{self._log_tail()}")
            time.sleep(0.1)

    @property
    def running(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def _log_tail(self, lines: int = 20) -> str:
        if not self.log_path.exists():
            return ""
        tail = self.log_path.read_text(errors="replace").splitlines()[-lines:]
        return "\nserver log:\n  " + "\n  ".join(tail) if tail else ""

    def stop(self, timeout: float = 20.0) -> None:
        """SIGTERM (the server drains and requeues running jobs), then SIGKILL if it does not exit."""
        if self._process is None:
            return
        if self._process.poll() is None:
            self._process.send_signal(signal.SIGTERM)
            try:
                self._process.wait(timeout)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        if self._process.stdout is not None:
            self._process.stdout.close()
        self._process = None

    def __enter__(self) -> "LocalServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def portable_mjcf(embodiment: str) -> str:
    """A suite robot's MJCF as one self-contained text, as a user would upload it.

    dm_control-style XMLs `<include>` shared asset files, which an upload cannot carry; MuJoCo's own
    re-serialization inlines them. Raises ValueError if anything in the result still names a file."""
    xml, assets = EMBODIMENTS[embodiment].model()
    canonical = compile_mjcf(xml, assets)[0]
    references = [e.tag for e in ET.fromstring(canonical).iter() if e.tag == "include" or "file" in e.attrib]
    if references:
        raise ValueError(f"{embodiment}'s MJCF still references files in {sorted(set(references))}")
    return canonical


def few_shot_demos(task: str) -> tuple[tuple[int, ...], list[dict[str, np.ndarray]]]:
    """(ids, arrays) of the task's committed 5-shot demonstrations, in the upload's per-trajectory form."""
    ids = load_splits().five_shot
    # The server validates the upload against the spec it derives from the uploaded XML; the ids recorded
    # in the files are not part of what is sent, so they are not checked here.
    dataset = TaskDataset(task, check=False)
    missing = [i for i in ids if i not in dataset.indices]
    if missing:
        raise FileNotFoundError(f"{task} lacks demonstrations {missing} in {dataset.folder}")
    return ids, [
        {"qpos": t.qpos, "qvel": t.qvel, "extras": t.extras, "action": t.action}
        for t in (dataset[i] for i in ids)
    ]


@dataclass(frozen=True)
class Prepared:
    embodiment: dict[str, Any]
    demonstrations: dict[str, Any]
    demo_ids: tuple[int, ...]
    job: Any
    """`metacontroller.client.Job`, finished."""
    job_seconds: float
    """Wall time from creating the job to seeing it succeed."""


def register_and_finetune(
    client: Any,
    task: str,
    steps: int,
    progress: bool = True,
    on_stage: Callable[[str], None] | None = None,
) -> Prepared:
    """Register the task's robot from its XML, upload its 5-shot demos, fine-tune `steps` steps and wait.

    `client`: a `metacontroller.client.Client`; `on_stage(message)` narrates each step."""
    say = on_stage or (lambda _: None)
    info = TASKS[task]
    extras_dim = EMBODIMENTS[info.embodiment].extras_dim
    embodiment = client.register_embodiment(portable_mjcf(info.embodiment), name=info.embodiment,
                                            extras_dim=extras_dim)  # fmt: skip
    say(f"registered {info.embodiment} from its MJCF as {embodiment['id']}: {len(embodiment['tokens'])} "
        f"tokens, nq={embodiment['nq']} nu={embodiment['nu']} extras={embodiment['extras_dim']}")  # fmt: skip
    ids, arrays = few_shot_demos(task)
    demos = client.upload_demonstrations(embodiment["id"], arrays, task=task)
    say(f"uploaded {demos['trajectories']} demonstrations ({demos['steps']} steps, dataset ids "
        f"{list(ids)}) as {demos['id']}")  # fmt: skip
    started = time.perf_counter()
    job = client.finetune(embodiment["id"], demos["id"], task=task, steps=steps)
    say(f"fine-tuning job {job.id}: {steps} steps on the adapter parameters only")
    job.wait(poll=0.2, progress=progress)
    return Prepared(embodiment, demos, ids, job, time.perf_counter() - started)
