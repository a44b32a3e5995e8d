"""register -> upload -> fine-tune -> stream 500 steps into a real dm_control pendulum, over gRPC and REST."""

import httpx
import numpy as np
import pytest
from dm_control import suite
from safetensors import safe_open

from metacontroller.client import Client, drive
from metacontroller.model.suite import embodiment_spec


@pytest.mark.parametrize("transport", ["grpc", "rest"])
def test_drive_500_steps(server, base_url, trained, transport):
    _, _, _, adapter_id = trained
    env = suite.load("pendulum", "swingup", task_kwargs={"random": 0})
    client = Client(base_url, grpc=f"127.0.0.1:{server.grpc_port}")
    with client, client.session(adapter_id, transport=transport) as session:
        assert session.transport == transport and session.spec.nq == 1
        result = drive(env, session, episodes=1, steps=500)
    actions = result.trajectories[0]["action"]
    assert actions.shape == (500, 1) and np.all(np.abs(actions) <= 1.0)
    assert len(result.returns) == 1 and np.isfinite(result.returns[0])


def test_job_record_events_and_adapter(base_url, trained, tmp_path):
    embodiment_id, demos_id, job_id, adapter_id = trained
    job = httpx.get(f"{base_url}/v1/finetune/jobs/{job_id}").json()
    assert job["status"] == "succeeded" and job["progress"] == 1.0 and job["adapter_id"] == adapter_id
    events = httpx.get(f"{base_url}/v1/finetune/jobs/{job_id}/events").json()
    assert [e["data"]["status"] for e in events if e["kind"] == "status"] == [
        "queued",
        "running",
        "succeeded",
    ]
    assert any(e["kind"] == "progress" and "loss" in e["data"] for e in events)
    adapter = httpx.get(f"{base_url}/v1/adapters/{adapter_id}").json()
    assert adapter["embodiment_id"] == embodiment_id and adapter["demonstrations_id"] == demos_id
    weights = httpx.get(f"{base_url}/v1/adapters/{adapter_id}/weights")
    assert weights.status_code == 200
    path = tmp_path / "a.safetensors"
    path.write_bytes(weights.content)
    with safe_open(str(path), framework="pt") as f:
        assert f.metadata()["metacontroller.adapter"] and len(list(f.keys())) > 0
    assert adapter_id in [a["id"] for a in httpx.get(f"{base_url}/v1/adapters").json()]


def test_raw_mujoco_drive_and_reset(server, base_url, trained):
    import mujoco

    model = mujoco.MjModel.from_xml_string(embodiment_spec("pendulum").mjcf)
    data = mujoco.MjData(model)
    with Client(base_url) as client, client.session(trained[3]) as session:
        result = drive((model, data), session, episodes=2, steps=20)
    assert [t["action"].shape for t in result.trajectories] == [(20, 1), (20, 1)]


def test_health_readiness_metrics(base_url):
    assert httpx.get(f"{base_url}/healthz").json() == {"status": "ok"}
    assert httpx.get(f"{base_url}/readyz").status_code == 200
    text = httpx.get(f"{base_url}/metrics").text
    names = ["request_seconds", "step_seconds", "active_sessions", 'jobs{status="succeeded"}']
    for name in (f"metacontroller_{n}" for n in names):
        assert name in text
    assert "/v1/embodiments" in httpx.get(f"{base_url}/openapi.json").json()["paths"]
