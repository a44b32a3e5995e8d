"""Real servers on loopback (port 0), a real SQLite file, a tiny random backbone saved to disk."""

import time
from pathlib import Path

import numpy as np
import pytest

from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.suite import embodiment_spec
from metacontroller.model.weights import Backbone
from metacontroller.service.app import Server
from metacontroller.service.settings import load_settings

TINY = ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, dropout=0.0, drop_path=0.0,
                   n_embodiment_slots=2, n_task_slots=2)  # fmt: skip
FAST_JOB = {"steps": 4, "batch_size": 2}
PENDULUM_XML = embodiment_spec("pendulum").mjcf
"""dm_control's pendulum, canonical MJCF (no asset files), so a real dm_control env can be driven."""


@pytest.fixture(scope="session")
def backbone_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("backbone")
    Backbone.random(TINY).save(directory)
    return directory


def start_server(data_dir: Path, backbone_dir: Path, **overrides) -> Server:
    settings = load_settings(
        data_dir=data_dir, backbone=str(backbone_dir), http_port=0, grpc_port=0, **overrides
    )
    server = Server(settings).start()
    deadline = time.monotonic() + 30
    while not server.backbone.ready:
        assert time.monotonic() < deadline, server.backbone.status
        time.sleep(0.02)
    return server


@pytest.fixture(scope="session")
def server(tmp_path_factory, backbone_dir):
    s = start_server(tmp_path_factory.mktemp("data"), backbone_dir, max_sessions=8)
    yield s
    s.stop()


@pytest.fixture(scope="session")
def base_url(server) -> str:
    return f"http://127.0.0.1:{server.http_port}"


def demos(count: int = 3, steps: int = 30, seed: int = 0, nq: int = 1, nu: int = 1) -> dict[str, np.ndarray]:
    """Stacked demo arrays (N, T, .) for a 1-joint robot: shapes and ranges, not skill."""
    rng = np.random.default_rng(seed)
    return {
        "qpos": rng.uniform(-np.pi, np.pi, (count, steps, nq)),
        "qvel": rng.normal(0, 1, (count, steps, nq)),
        "action": rng.uniform(-1, 1, (count, steps, nu)),
    }


@pytest.fixture(scope="session")
def server_factory(backbone_dir):
    """`server_factory(data_dir, **settings)`: a started server (the caller stops it)."""
    return lambda data_dir, **overrides: start_server(data_dir, backbone_dir, **overrides)


@pytest.fixture(scope="session")
def pendulum_xml() -> str:
    return PENDULUM_XML


@pytest.fixture(scope="session")
def trained(server, base_url):
    """(embodiment, demonstrations, job, adapter ids) of one fine-tuned pendulum adapter."""
    from metacontroller.client import Client

    with Client(base_url) as client:
        embodiment = client.register_embodiment(PENDULUM_XML, name="pendulum")
        uploaded = client.upload_demonstrations(embodiment["id"], demos(), task="swingup")
        job = client.finetune(embodiment["id"], uploaded["id"], **FAST_JOB).wait(timeout=60, progress=False)
    return embodiment["id"], uploaded["id"], job.id, job.adapter_id
