"""A server killed mid-job loses nothing; API keys isolate owners on both transports."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import grpc
import httpx
import numpy as np
import pytest

from metacontroller.client import ApiError, Client
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

ONE_JOINT = (
    '<mujoco model="arm"><worldbody><body><joint name="j" type="hinge" axis="0 0 1"/><geom size=".1"/>'
    '</body></worldbody><actuator><motor joint="j" ctrlrange="-1 1"/></actuator></mujoco>'
)


def _demos():
    rng = np.random.default_rng(0)
    return {"qpos": rng.normal(size=(3, 20, 1)), "qvel": rng.normal(size=(3, 20, 1)),
            "action": rng.uniform(-1, 1, (3, 20, 1))}  # fmt: skip


def _serve(data_dir: Path, backbone_dir: Path, attempts: int) -> tuple[subprocess.Popen, str]:
    ports = ["--http-port", "0", "--grpc-port", "0"]
    command = [str(Path(sys.executable).with_name("metacontroller")), "serve", *ports,
               "--data-dir", str(data_dir), "--backbone", str(backbone_dir)]  # fmt: skip
    env = {**os.environ, "METACONTROLLER_JOB_MAX_ATTEMPTS": str(attempts)}
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    line = process.stdout.readline()
    assert line.startswith("REST "), line
    url = line.split()[1]
    deadline = time.monotonic() + 60
    while httpx.get(f"{url}/readyz").status_code != 200:
        assert time.monotonic() < deadline
        time.sleep(0.1)
    return process, url


def _wait(url: str, job_id: str, predicate, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        job = httpx.get(f"{url}/v1/finetune/jobs/{job_id}").json()
        if predicate(job):
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.1)


@pytest.mark.parametrize("attempts", [1, 2])
def test_killed_mid_job(tmp_path, backbone_dir, attempts):
    process, url = _serve(tmp_path, backbone_dir, attempts)
    try:
        client = Client(url)
        embodiment = client.register_embodiment(ONE_JOINT)["id"]
        demos = client.upload_demonstrations(embodiment, _demos())["id"]
        job = client.finetune(embodiment, demos, steps=20000, batch_size=1)
        _wait(url, job.id, lambda j: j["status"] == "running" and j["progress"] > 0)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    process, url = _serve(tmp_path, backbone_dir, attempts)
    try:
        if attempts == 1:
            job = _wait(url, job.id, lambda j: j["status"] == "failed")
            assert "server stopped while the job was running" in job["error"]
        else:  # resumed: it runs again, and cancel works mid-run
            _wait(url, job.id, lambda j: j["status"] == "running" and j["attempts"] == 2)
            assert httpx.post(f"{url}/v1/finetune/jobs/{job.id}/cancel").status_code == 200
            job = _wait(url, job.id, lambda j: j["status"] == "cancelled")
        assert job["adapter_id"] is None and httpx.get(f"{url}/v1/adapters").json() == []
        assert not list(tmp_path.rglob(".tmp-*")) and not list((tmp_path / "blobs").rglob("*.safetensors"))
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(30)


def test_api_keys_isolate_owners(tmp_path, server_factory):
    server = server_factory(tmp_path, api_keys=("alice-key", "bob-key"))
    url = f"http://127.0.0.1:{server.http_port}"
    try:
        assert httpx.get(f"{url}/v1/embodiments").status_code == 401
        assert httpx.get(f"{url}/v1/embodiments", headers={"Authorization": "Bearer nope"}).status_code == 401
        assert httpx.get(f"{url}/readyz").status_code == 200  # probes need no key
        alice, bob = Client(url, api_key="alice-key"), Client(url, api_key="bob-key")
        embodiment = alice.register_embodiment(ONE_JOINT)["id"]
        demos = alice.upload_demonstrations(embodiment, _demos())["id"]
        assert [e["id"] for e in alice.embodiments()] == [embodiment] and bob.embodiments() == []
        with pytest.raises(ApiError) as info:
            bob.upload_demonstrations(embodiment, _demos())
        assert info.value.status == 404
        with pytest.raises(ApiError) as info:
            bob.finetune(embodiment, demos)
        assert info.value.status == 404
        job = alice.finetune(embodiment, demos, steps=2, batch_size=1).wait(timeout=60, progress=False)
        assert bob.adapters() == [] and [a["id"] for a in alice.adapters()] == [job.adapter_id]
        with grpc.insecure_channel(f"127.0.0.1:{server.grpc_port}") as channel:
            stub = controller_pb2_grpc.ControllerStub(channel)
            request = controller_pb2.CreateSessionRequest(adapter_id=job.adapter_id)
            with pytest.raises(grpc.RpcError) as rpc:
                stub.CreateSession(request)
            assert rpc.value.code() == grpc.StatusCode.UNAUTHENTICATED
            with pytest.raises(grpc.RpcError) as rpc:
                stub.CreateSession(request, metadata=(("authorization", "Bearer bob-key"),))
            assert rpc.value.code() == grpc.StatusCode.NOT_FOUND
            reply = stub.CreateSession(request, metadata=(("authorization", "Bearer alice-key"),))
            assert reply.spec.nq == 1
    finally:
        server.stop()
