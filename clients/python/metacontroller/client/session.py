"""A control session: one observation in, one action out, over a gRPC stream (or REST, one call a step)."""

import queue
from collections.abc import Sequence
from dataclasses import dataclass

import grpc
import httpx
import numpy as np

from metacontroller.client.errors import ApiError
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

STEP_TIMEOUT_SECONDS = 30.0


@dataclass(frozen=True)
class SessionSpec:
    """What every observation must hold."""

    embodiment_id: str
    task: str
    nq: int
    nv: int
    extras_dim: int
    actuators: tuple[str, ...]
    ctrl_low: np.ndarray
    ctrl_high: np.ndarray


def _vector(values: Sequence[float] | np.ndarray | None) -> list[float]:
    return [] if values is None else np.asarray(values, dtype=np.float64).ravel().tolist()


class Session:
    """Use as a context manager (closes the session on exit). `act` resets history when `reset=True`."""

    def __init__(self, id: str, spec: SessionSpec, http: httpx.Client, channel: grpc.Channel | None,
                 metadata: tuple[tuple[str, str], ...]) -> None:  # fmt: skip
        self.id = id
        self.spec = spec
        self._http = http
        self._stub = controller_pb2_grpc.ControllerStub(channel) if channel is not None else None
        self._metadata = metadata
        self._requests: queue.SimpleQueue | None = None
        self._responses = None
        self.last_server_time_ms = 0.0

    @property
    def transport(self) -> str:
        return "grpc" if self._stub is not None else "rest"

    def act(self, qpos, qvel, extras=None, reset: bool = False) -> np.ndarray:
        """Controls in `spec.actuators` order, clipped to ctrlrange by the server."""
        if self._stub is None:
            return self._act_rest(qpos, qvel, extras, reset)
        if self._responses is None:
            self._open_stream()
        assert self._requests is not None and self._responses is not None
        frame = controller_pb2.Observation(session_id=self.id, qpos=_vector(qpos), qvel=_vector(qvel),
                                           extras=_vector(extras), reset=reset)  # fmt: skip
        self._requests.put(frame)
        try:
            reply = next(self._responses)
        except grpc.RpcError as e:
            self._end_stream()  # the server ended this stream; the session lives on for the next one
            raise ApiError(e.code().name, "RpcError", e.details() or "") from None
        self.last_server_time_ms = reply.server_time_ms
        return np.asarray(reply.action, dtype=np.float64)

    def _open_stream(self) -> None:
        assert self._stub is not None
        self._requests = queue.SimpleQueue()
        self._responses = self._stub.StreamActions(iter(self._requests.get, None), metadata=self._metadata)

    def _end_stream(self) -> None:
        if self._requests is not None:
            self._requests.put(None)
        self._requests = self._responses = None

    def _act_rest(self, qpos, qvel, extras, reset: bool) -> np.ndarray:
        body = {"qpos": _vector(qpos), "qvel": _vector(qvel), "reset": reset}
        if extras is not None:
            body["extras"] = _vector(extras)
        reply = _json(self._http.post(f"/v1/sessions/{self.id}/act", json=body))
        self.last_server_time_ms = reply["server_time_ms"]
        return np.asarray(reply["action"], dtype=np.float64)

    def close(self) -> None:
        self._end_stream()
        if self._stub is not None:
            try:
                self._stub.CloseSession(controller_pb2.CloseSessionRequest(session_id=self.id),
                                        metadata=self._metadata, timeout=STEP_TIMEOUT_SECONDS)  # fmt: skip
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.NOT_FOUND:
                    raise ApiError(e.code().name, "RpcError", e.details() or "") from None
        else:
            response = self._http.delete(f"/v1/sessions/{self.id}")
            if response.status_code != 404:
                _json(response)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _json(response: httpx.Response):
    """The body of a successful response; ApiError with the server's message otherwise."""
    if response.is_success:
        return response.json() if response.content else None
    try:
        error = response.json()["error"]
        raise ApiError(response.status_code, error["type"], error["message"])
    except (ValueError, KeyError, TypeError):
        raise ApiError(response.status_code, "HTTPError", response.text[:500]) from None
