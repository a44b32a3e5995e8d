"""Micro-batched stepping: many concurrent gRPC sessions of one adapter, compared with unbatched steps."""

import threading
import time

import grpc
import numpy as np
import pytest
import torch

from metacontroller.client import Client
from metacontroller.service import batching
from metacontroller.service.batching import StepBatcher
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

from .conftest import FAST_JOB, PENDULUM_XML, demos

SESSIONS, STEPS = 16, 200


@pytest.fixture(scope="module")
def batching_server(tmp_path_factory, server_factory):
    """A server of its own (16 sessions need more than the shared one's 8) with one fine-tuned adapter."""
    server = server_factory(tmp_path_factory.mktemp("batching"), max_sessions=40)
    base_url = f"http://127.0.0.1:{server.http_port}"
    with Client(base_url) as client:
        embodiment = client.register_embodiment(PENDULUM_XML, name="pendulum")
        uploaded = client.upload_demonstrations(embodiment["id"], demos(), task="swingup")
        job = client.finetune(embodiment["id"], uploaded["id"], **FAST_JOB).wait(timeout=60, progress=False)
    yield server, job.adapter_id
    server.stop()


def frames(seed: int) -> list[tuple[list[float], list[float], bool]]:
    """STEPS (qpos, qvel, reset) of one session: its own numbers, resets at its own steps."""
    rng = np.random.default_rng(seed)
    return [([float(rng.uniform(-3, 3))], [float(rng.normal())], i % (37 + seed) == 0) for i in range(STEPS)]


def stream(stub: controller_pb2_grpc.ControllerStub, session_id: str, inputs, start: threading.Barrier):
    def requests():
        start.wait()
        for qpos, qvel, reset in inputs:
            yield controller_pb2.Observation(session_id=session_id, qpos=qpos, qvel=qvel, reset=reset)

    return [list(a.action) for a in stub.StreamActions(requests())]


def unbatched(server, adapter_id: str, inputs) -> list[list[float]]:
    """The same steps on a fresh policy of the same adapter, one by one on this thread (no batcher)."""
    loaded = server.core.adapters.get(adapter_id, lambda: pytest.fail("adapter not loaded"))
    policy = loaded.runtime.new_policy()
    out = []
    for qpos, qvel, reset in inputs:
        if reset:
            policy.reset()
        out.append(policy.act(np.array(qpos), np.array(qvel)).tolist())
    return out


def test_16_threads_equal_unbatched_and_fail_alone(batching_server):
    server, adapter_id = batching_server
    core = server.core
    batches_before = core.metrics.registry.get_sample_value("metacontroller_batch_sessions_count") or 0.0
    results: dict[int, list] = {}
    errors: list[BaseException] = []
    bad_code: list[grpc.StatusCode] = []
    start = threading.Barrier(SESSIONS + 1)
    with grpc.insecure_channel(f"127.0.0.1:{server.grpc_port}") as channel:
        stub = controller_pb2_grpc.ControllerStub(channel)
        ids = [stub.CreateSession(controller_pb2.CreateSessionRequest(adapter_id=adapter_id)).session_id
               for _ in range(SESSIONS + 1)]  # fmt: skip

        def robot(k: int) -> None:
            try:
                results[k] = stream(stub, ids[k], frames(k), start)
            except BaseException as e:
                errors.append(e)

        def bad_robot() -> None:  # a wrong frame mid-stream fails this stream only
            inputs = frames(99)[:50] + [([0.0, 1.0], [0.0], False)]
            try:
                stream(stub, ids[SESSIONS], inputs, start)
            except grpc.RpcError as e:
                bad_code.append(e.code())

        threads = [threading.Thread(target=robot, args=(k,)) for k in range(SESSIONS)]
        threads.append(threading.Thread(target=bad_robot))
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=60)
        assert not any(t.is_alive() for t in threads), "a stream hung"
    assert not errors, errors
    assert bad_code == [grpc.StatusCode.INVALID_ARGUMENT]
    for k in range(SESSIONS):
        np.testing.assert_allclose(results[k], unbatched(server, adapter_id, frames(k)), rtol=0, atol=1e-5)
    registry = core.metrics.registry
    batches = registry.get_sample_value("metacontroller_batch_sessions_count") - batches_before
    assert batches < SESSIONS * STEPS, "no step was batched with another"


def test_close_and_delete_while_streaming(batching_server):
    server, adapter_id = batching_server
    with Client(f"http://127.0.0.1:{server.http_port}", grpc=f"127.0.0.1:{server.grpc_port}") as client:
        # A second adapter of its own: deleting it must end its sessions' streams with NOT_FOUND.
        embodiment = client.register_embodiment(PENDULUM_XML, name="pendulum")
        uploaded = client.upload_demonstrations(embodiment["id"], demos(seed=1), task="swingup")
        job = client.finetune(embodiment["id"], uploaded["id"], **FAST_JOB)
        doomed = job.wait(timeout=60, progress=False).adapter_id
        outcomes: dict[int, str] = {}
        started = threading.Barrier(5)

        def robot(k: int, adapter: str, steps: int) -> None:
            try:
                with client.session(adapter, transport="grpc") as session:  # closed while others step
                    for i in range(steps):
                        session.act([0.1 * i], [0.0])
                        if i == 5:
                            started.wait()
                outcomes[k] = "done"
            except Exception as e:
                outcomes[k] = str(getattr(e, "status", e))

        plans = [(adapter_id, 20), (adapter_id, 300), (doomed, 10_000), (doomed, 10_000)]
        threads = [threading.Thread(target=robot, args=(k, *plan)) for k, plan in enumerate(plans)]
        for thread in threads:
            thread.start()
        started.wait(timeout=30)
        client.delete_adapter(doomed)
        for thread in threads:
            thread.join(timeout=60)
        assert not any(t.is_alive() for t in threads), "a stream hung"
    assert outcomes == {0: "done", 1: "done", 2: "NOT_FOUND", 3: "NOT_FOUND"}


def test_a_failed_batch_fails_its_callers_and_the_worker_goes_on(monkeypatch):
    monkeypatch.setattr(batching, "IDLE_SECONDS", 0.05)
    calls: list[int] = []

    def step_fn(policies, states):
        calls.append(len(policies))
        if float(states.sum()) < 0:
            raise ValueError("bad batch")
        return states[:, :, 0] * 2

    batcher = StepBatcher(step_fn, window_seconds=0.001, max_batch=4)
    with pytest.raises(ValueError, match="bad batch"):
        batcher.step("a", -torch.ones(2, 3))
    torch.testing.assert_close(batcher.step("a", torch.ones(2, 3)), torch.full((2,), 2.0))
    deadline = time.monotonic() + 5
    while batcher._running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert batcher._running == 0  # idle: the worker ended, and the next step starts another
    torch.testing.assert_close(batcher.step("b", torch.ones(2, 3)), torch.full((2,), 2.0))
    assert calls == [1, 1, 1]


@pytest.mark.parametrize("workers", [1, 2])
def test_concurrent_steps_share_batches_in_order(workers):
    threads_used: set[int] = set()

    def step_fn(policies, states):
        threads_used.add(threading.get_ident())
        return states[:, :, 0] + 0

    batcher = StepBatcher(step_fn, window_seconds=0.05, max_batch=8, workers=workers)
    sizes: list[int] = []
    batcher.on_batch = lambda size, cpu: sizes.append(size)
    results: dict[int, list[float]] = {}
    start = threading.Barrier(8)

    def caller(k: int) -> None:
        start.wait()
        results[k] = [float(batcher.step(k, torch.full((1, 3), 100.0 * k + i))[0]) for i in range(20)]

    threads = [threading.Thread(target=caller, args=(k,)) for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert results == {k: [100.0 * k + i for i in range(20)] for k in range(8)}
    assert max(sizes) > 1 and sum(sizes) == 160
    assert len(threads_used) == workers
