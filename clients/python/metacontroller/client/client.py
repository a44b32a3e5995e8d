"""`Client`: the REST resources (embodiments, demonstrations, jobs, adapters) and control sessions."""

import io
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import grpc
import httpx
import numpy as np

from metacontroller.client.errors import ApiError
from metacontroller.client.session import STEP_TIMEOUT_SECONDS, Session, SessionSpec, _json
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

TERMINAL = ("succeeded", "failed", "cancelled")
MAX_MESSAGE_BYTES = 4 << 20
BAR_WIDTH = 30


class Job:
    """A fine-tuning job; `wait()` polls until it ends, printing progress."""

    def __init__(self, client: "Client", data: dict[str, Any]) -> None:
        self._client = client
        self.data = data

    @property
    def id(self) -> str:
        return self.data["id"]

    @property
    def status(self) -> str:
        return self.data["status"]

    @property
    def adapter_id(self) -> str | None:
        return self.data.get("adapter_id")

    def refresh(self) -> "Job":
        self.data = self._client._get(f"/v1/finetune/jobs/{self.id}")
        return self

    def events(self, after: int = 0) -> list[dict[str, Any]]:
        return self._client._get(f"/v1/finetune/jobs/{self.id}/events", params={"after": after})

    def cancel(self) -> "Job":
        self.data = self._client._post(f"/v1/finetune/jobs/{self.id}/cancel")
        return self

    def wait(self, timeout: float | None = None, poll: float = 0.5, progress: bool = True) -> "Job":
        """Block until the job ends, drawing a progress bar on stderr; raises ApiError if it failed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        seen, bar = 0, ""
        while True:
            done = self.refresh().status in TERMINAL
            for event in self.events(after=seen):  # after the end too: the last progress event counts
                seen = event["seq"]
                if progress and event["kind"] == "progress" and "loss" in event["data"]:
                    bar = _bar(event["data"])
                    sys.stderr.write(f"\r{self.id} {bar}")
                    sys.stderr.flush()
            if done:
                break
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {self.id} still {self.status} after {timeout} s")
            time.sleep(poll)
        if progress:
            sys.stderr.write(f"\r{self.id} {bar} {self.status}\n")
        if self.status == "failed":
            raise ApiError("failed", "JobFailed", self.data.get("error") or "")
        return self


def _bar(data: Mapping[str, Any]) -> str:
    """`[#######.......] 120/300 loss 0.1234` from a progress event."""
    step, total = int(data.get("step", 0)), max(int(data.get("total", 1)), 1)
    filled = BAR_WIDTH * min(step, total) // total
    return f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {step}/{total} loss {float(data['loss']):.4f}"


def _npz(arrays: Mapping[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{k: np.asarray(v) for k, v in arrays.items()})
    return buffer.getvalue()


class Client:
    """`Client("http://host:8000", api_key=..., grpc="host:50051")`: sessions stream over gRPC when
    `grpc` is given, else step over REST."""

    def __init__(self, url: str, api_key: str | None = None, grpc: str | None = None,
                 timeout: float = 60.0) -> None:  # fmt: skip
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self._http = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout)
        self._metadata = (("authorization", f"Bearer {api_key}"),) if api_key else ()
        self._grpc_target = grpc
        self._channel: Any = None

    def close(self) -> None:
        self._http.close()
        if self._channel is not None:
            self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _get(self, path: str, **kwargs: Any) -> Any:
        return _json(self._http.get(path, **kwargs))

    def _post(self, path: str, **kwargs: Any) -> Any:
        return _json(self._http.post(path, **kwargs))

    # --- resources --------------------------------------------------------------------------------------
    def register_embodiment(self, mjcf: str | Path, name: str = "", extras_dim: int = 0) -> dict[str, Any]:
        """`mjcf`: XML text or a path to an .xml file."""
        text = Path(mjcf).read_text() if isinstance(mjcf, Path) or str(mjcf).endswith(".xml") else str(mjcf)
        return self._post("/v1/embodiments", json={"mjcf": text, "name": name, "extras_dim": extras_dim})

    def embodiments(self) -> list[dict[str, Any]]:
        return self._get("/v1/embodiments")

    def upload_demonstrations(
        self,
        embodiment_id: str,
        demonstrations: str | Path | Mapping[str, np.ndarray] | Sequence[Mapping[str, Any]],
        task: str = "",
    ) -> dict[str, Any]:
        """From an NPZ path, a dict of stacked arrays (`qpos [N,T,nq]`, ...) or a list of trajectory dicts."""
        path = f"/v1/embodiments/{embodiment_id}/demonstrations"
        if isinstance(demonstrations, str | Path):
            data = Path(demonstrations).read_bytes()
        elif isinstance(demonstrations, Mapping):
            data = _npz(demonstrations)
        else:
            trajectories = [
                {k: np.asarray(v, dtype=np.float64).tolist() for k, v in t.items() if v is not None}
                for t in demonstrations
            ]
            return self._post(path, json={"trajectories": trajectories, "task": task})
        return self._post(path, files={"file": ("demos.npz", data)}, data={"task": task})

    def finetune(self, embodiment_id: str, demonstrations_id: str, task: str | None = None,
                 **hyperparameters: Any) -> Job:  # fmt: skip
        """Start a job. Hyperparameters: steps, learning_rate, lora_rank, batch_size (query windows per
        step)."""
        body = {"embodiment_id": embodiment_id, "demonstrations_id": demonstrations_id, "task": task,
                "hyperparameters": hyperparameters}  # fmt: skip
        return Job(self, self._post("/v1/finetune/jobs", json=body))

    def job(self, id: str) -> Job:
        return Job(self, self._get(f"/v1/finetune/jobs/{id}"))

    def adapters(self) -> list[dict[str, Any]]:
        return self._get("/v1/adapters")

    def adapter(self, id: str) -> dict[str, Any]:
        """Metadata of one adapter (task, backbone hash, training metrics)."""
        return self._get(f"/v1/adapters/{id}")

    def delete_adapter(self, id: str) -> None:
        _json(self._http.delete(f"/v1/adapters/{id}"))

    # --- sessions ---------------------------------------------------------------------------------------
    def session(self, adapter_id: str, transport: str = "auto") -> Session:
        """Open a control session; `transport`: `grpc`, `rest`, or `auto` (gRPC when configured)."""
        use_grpc = transport == "grpc" or (transport == "auto" and self._grpc_target is not None)
        if not use_grpc:
            reply = self._post("/v1/sessions", json={"adapter_id": adapter_id})
            spec = reply["spec"]
            return Session(reply["session_id"], _spec(spec), self._http, None, self._metadata)
        if self._channel is None:
            if self._grpc_target is None:
                raise ValueError("transport='grpc' needs Client(..., grpc='host:port')")
            options = [("grpc.max_receive_message_length", MAX_MESSAGE_BYTES)]
            self._channel = grpc.insecure_channel(self._grpc_target, options=options)
        stub = controller_pb2_grpc.ControllerStub(self._channel)
        try:
            reply = stub.CreateSession(controller_pb2.CreateSessionRequest(adapter_id=adapter_id),
                                       metadata=self._metadata, timeout=STEP_TIMEOUT_SECONDS)  # fmt: skip
        except grpc.RpcError as e:
            raise ApiError(e.code().name, "RpcError", e.details() or "") from None
        s = reply.spec
        spec = {"embodiment_id": s.embodiment_id, "task": s.task, "nq": s.nq, "nv": s.nv,
                "extras_dim": s.extras_dim, "actuators": list(s.actuators), "ctrl_low": list(s.ctrl_low),
                "ctrl_high": list(s.ctrl_high)}  # fmt: skip
        return Session(reply.session_id, _spec(spec), self._http, self._channel, self._metadata)


def _spec(d: Mapping[str, Any]) -> SessionSpec:
    return SessionSpec(
        embodiment_id=d["embodiment_id"],
        task=d["task"],
        nq=int(d["nq"]),
        nv=int(d["nv"]),
        extras_dim=int(d["extras_dim"]),
        actuators=tuple(d["actuators"]),
        ctrl_low=np.asarray(d["ctrl_low"], dtype=np.float64),
        ctrl_high=np.asarray(d["ctrl_high"], dtype=np.float64),
    )
