"""Every bad input gets its status code and a message naming what is wrong."""

import io

import grpc
import httpx
import numpy as np
import pytest

from metacontroller.model.suite import embodiment_spec
from metacontroller.v1 import controller_pb2, controller_pb2_grpc


@pytest.fixture(scope="module")
def pendulum(base_url, pendulum_xml) -> str:
    return httpx.post(f"{base_url}/v1/embodiments", json={"mjcf": pendulum_xml}).json()["id"]


PENDULUM = embodiment_spec("pendulum").mjcf
BALL = "<body><joint type='ball'/><geom size='.1'/></body>"
HEIGHT_FIELD = ('<mujoco><asset><hfield name="h" nrow="40000" ncol="40000" size="1 1 1 1"/></asset>'
                '<worldbody><geom type="hfield" hfield="h"/></worldbody></mujoco>')  # fmt: skip
NAN_AT_7 = np.where(np.arange(30)[None, :, None] == 7, np.nan, 0.0)


def demos(**kwargs):
    rng = np.random.default_rng(0)
    count, steps = kwargs.get("count", 3), kwargs.get("steps", 30)
    return {"qpos": rng.uniform(-3, 3, (count, steps, 1)), "qvel": rng.normal(0, 1, (count, steps, 1)),
            "action": rng.uniform(-1, 1, (count, steps, 1))}  # fmt: skip


def npz(arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def expect(response: httpx.Response, status: int, *words: str) -> None:
    assert response.status_code == status, response.text
    message = response.json()["error"]["message"]
    assert all(w in message for w in words), message


@pytest.mark.parametrize(
    "body, status, words",
    [
        ({"mjcf": "<mujoco><worldbody>"}, 422, ["not well-formed"]),
        ({"mjcf": f"<mujoco><worldbody>{BALL}</worldbody></mujoco>"}, 422, ["ball"]),
        ({"mjcf": PENDULUM, "extras_dim": 9}, 422, ["extras_dim"]),
        ({"name": "x"}, 422, ["mjcf"]),
        ({"mjcf": "<mujoco>" + " " * (2 << 20) + "</mujoco>"}, 413, ["limit"]),
        # 6.4 GB of height field: compiled in the server's process, it would take the server down.
        ({"mjcf": HEIGHT_FIELD}, 422, ["GiB of memory"]),
    ],
)
def test_bad_embodiments(base_url, body, status, words):
    expect(httpx.post(f"{base_url}/v1/embodiments", json=body), status, *words)
    assert httpx.get(f"{base_url}/healthz").status_code == 200


def test_multipart_embodiment_without_file(base_url):
    expect(httpx.post(f"{base_url}/v1/embodiments", files={"other": ("a.xml", b"<mujoco/>")}), 422, "mjcf")


def _bad(**changes):
    arrays = demos()
    arrays.update(changes)
    return arrays


@pytest.mark.parametrize(
    "arrays, words",
    [
        (_bad(qpos=np.zeros((3, 30, 2))), ["qpos", "shape"]),
        ({k: v for k, v in demos().items() if k != "qvel"}, ["qvel"]),
        (_bad(qvel=NAN_AT_7 + demos()["qvel"]), ["trajectory 0", "qvel", "step 7"]),
        (_bad(action=np.full((3, 30, 1), 5.0)), ["trajectory 0", "action[0, 0]", "ctrlrange"]),
        (demos(steps=3), ["trajectory 0", "3 steps"]),
        (_bad(velocity=np.zeros((3, 30, 1))), ["unknown", "velocity"]),
    ],
)  # fmt: skip
def test_bad_npz_demonstrations(base_url, pendulum, arrays, words):
    url = f"{base_url}/v1/embodiments/{pendulum}/demonstrations"
    expect(httpx.post(url, files={"file": ("d.npz", npz(arrays))}), 422, *words)


def test_bad_json_demonstrations(base_url, pendulum):
    url = f"{base_url}/v1/embodiments/{pendulum}/demonstrations"
    good = {k: v[0].tolist() for k, v in demos(count=1).items()}
    second = {**good, "action": [[2.0]] * 30}
    expect(httpx.post(url, json={"trajectories": [good, second]}), 422, "trajectory 1", "action", "ctrlrange")
    expect(httpx.post(url, json={"trajectories": []}), 422, "no trajectories")
    expect(httpx.post(url, files={"file": ("d.npz", b"not a zip")}), 422, "NPZ")
    missing = f"{base_url}/v1/embodiments/emb_nope/demonstrations"
    expect(httpx.post(missing, json={"trajectories": [good]}), 404, "emb_nope")
    assert httpx.post(url, json={"trajectories": [good]}).status_code == 201


def test_bad_jobs(base_url, trained):
    embodiment, demos_id, job_id, _ = trained
    jobs = f"{base_url}/v1/finetune/jobs"
    body = {"embodiment_id": embodiment, "demonstrations_id": demos_id}
    expect(httpx.post(jobs, json={**body, "hyperparameters": {"steps": 0}}), 422, "steps")
    expect(httpx.post(jobs, json={**body, "hyperparameters": {"learning_rate": 5}}), 422, "learning_rate")
    expect(httpx.post(jobs, json={**body, "hyperparameters": {"lora_rank": 99}}), 422, "lora_rank")
    expect(httpx.post(jobs, json={**body, "demonstrations_id": "demo_x"}), 404, "demo_x")
    expect(httpx.post(f"{jobs}/{job_id}/cancel"), 409, "succeeded")
    expect(httpx.get(f"{jobs}/job_missing"), 404, "job_missing")


def test_bad_sessions(server, base_url, trained):
    expect(httpx.post(f"{base_url}/v1/sessions", json={"adapter_id": "adp_missing"}), 404, "adp_missing")
    session = httpx.post(f"{base_url}/v1/sessions", json={"adapter_id": trained[3]}).json()["session_id"]
    act = f"{base_url}/v1/sessions/{session}/act"
    expect(httpx.post(act, json={"qpos": [0.0, 1.0], "qvel": [0.0]}), 422, "qpos", "needs 1")
    expect(httpx.post(act, json={"qpos": [0.0], "qvel": ["x"]}), 422, "qvel")
    assert httpx.post(act, json={"qpos": [0.0], "qvel": [0.0]}).status_code == 200  # the session survived
    assert httpx.delete(f"{base_url}/v1/sessions/{session}").status_code == 204
    expect(httpx.post(act, json={"qpos": [0.0], "qvel": [0.0]}), 404, session)


def test_session_limit_is_429(server, base_url, trained):
    opened = []
    try:
        while True:
            r = httpx.post(f"{base_url}/v1/sessions", json={"adapter_id": trained[3]})
            if r.status_code != 201:
                break
            opened.append(r.json()["session_id"])
        expect(r, 429, "sessions")
        assert len(opened) <= server.settings.max_sessions
    finally:
        for s in opened:
            httpx.delete(f"{base_url}/v1/sessions/{s}")


def test_grpc_wrong_frame_is_invalid_argument_and_session_survives(server, trained):
    with grpc.insecure_channel(f"127.0.0.1:{server.grpc_port}") as channel:
        stub = controller_pb2_grpc.ControllerStub(channel)
        session = stub.CreateSession(controller_pb2.CreateSessionRequest(adapter_id=trained[3])).session_id
        obs = controller_pb2.Observation
        frames = [obs(session_id=session, qpos=[0.0], qvel=[0.0]), obs(qpos=[0.0, 1.0, 2.0], qvel=[0.0])]
        replies = stub.StreamActions(iter(frames))
        assert len(next(replies).action) == 1
        with pytest.raises(grpc.RpcError) as info:
            next(replies)
        assert info.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "qpos" in info.value.details()
        again = stub.StreamActions(iter([obs(session_id=session, qpos=[0.1], qvel=[0.0])]))
        assert [r.step for r in again] == [1]  # same session, same episode: it survived
        with pytest.raises(grpc.RpcError) as info:
            stub.CreateSession(controller_pb2.CreateSessionRequest(adapter_id="adp_missing"))
        assert info.value.code() == grpc.StatusCode.NOT_FOUND
        stub.CloseSession(controller_pb2.CloseSessionRequest(session_id=session))


def test_grpc_health_and_reflection(server):
    from grpc_health.v1 import health_pb2, health_pb2_grpc
    from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

    with grpc.insecure_channel(f"127.0.0.1:{server.grpc_port}") as channel:
        status = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(service=""))
        assert status.status == health_pb2.HealthCheckResponse.SERVING
        request = reflection_pb2.ServerReflectionRequest(list_services="")
        reply = next(reflection_pb2_grpc.ServerReflectionStub(channel).ServerReflectionInfo(iter([request])))
        names = [s.name for s in reply.list_services_response.service]
        assert "metacontroller.v1.Controller" in names
