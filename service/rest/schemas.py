"""Wire schemas: what REST clients send and receive (storage records stay in service/stores/records.py)."""

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.service.runtime import Session
from metacontroller.service.stores.records import (
    AdapterRecord,
    DemonstrationsRecord,
    EmbodimentRecord,
    JobEvent,
    JobRecord,
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class EmbodimentCreate(_Strict):
    name: str = Field("", max_length=200)
    mjcf: str
    extras_dim: int = Field(0, ge=0)


class EmbodimentPublic(BaseModel):
    id: str
    name: str
    content_id: str
    """Hash of the canonical MJCF (the same robot always has the same content id)."""
    tokens: list[dict[str, Any]]
    nq: int
    nv: int
    nu: int
    extras_dim: int
    actuators: list[dict[str, Any]]
    created_at: float

    @classmethod
    def of(cls, record: EmbodimentRecord) -> "EmbodimentPublic":
        spec = record.spec
        return cls(
            id=record.id,
            name=record.name,
            content_id=spec["id"],
            tokens=spec["tokens"],
            nq=spec["nq"],
            nv=spec["nv"],
            nu=spec["nu"],
            extras_dim=spec["extras_dim"],
            actuators=spec["actuators"],
            created_at=record.created_at,
        )


class TrajectoryIn(_Strict):
    qpos: list[list[float]]
    qvel: list[list[float]]
    action: list[list[float]]
    extras: list[list[float]] | None = None


class DemonstrationsCreate(_Strict):
    trajectories: list[TrajectoryIn]
    task: str = Field("", max_length=200)


class DemonstrationsPublic(BaseModel):
    id: str
    embodiment_id: str
    task: str
    trajectories: int
    steps: int
    created_at: float

    @classmethod
    def of(cls, r: DemonstrationsRecord) -> "DemonstrationsPublic":
        return cls(id=r.id, embodiment_id=r.embodiment_id, task=r.task, trajectories=r.trajectories,
                   steps=r.steps, created_at=r.created_at)  # fmt: skip


class Hyperparameters(_Strict):
    steps: int | None = None
    learning_rate: float | None = None
    lora_rank: int | None = None
    batch_size: int | None = None


class JobCreate(_Strict):
    embodiment_id: str
    demonstrations_id: str
    task: str | None = Field(None, max_length=200)
    hyperparameters: Hyperparameters = Hyperparameters()


class JobPublic(BaseModel):
    id: str
    object: Literal["finetune.job"] = "finetune.job"
    embodiment_id: str
    demonstrations_id: str
    task: str
    hyperparameters: dict[str, Any]
    status: str
    progress: float
    adapter_id: str | None
    error: str | None
    attempts: int
    created_at: float
    started_at: float | None
    finished_at: float | None

    @classmethod
    def of(cls, r: JobRecord) -> "JobPublic":
        return cls(**{k: getattr(r, k) for k in cls.model_fields if k != "object"})


class JobEventPublic(BaseModel):
    seq: int
    created_at: float
    kind: str
    data: dict[str, Any]

    @classmethod
    def of(cls, e: JobEvent) -> "JobEventPublic":
        return cls(seq=e.seq, created_at=e.created_at, kind=e.kind, data=e.data)


class AdapterPublic(BaseModel):
    id: str
    embodiment_id: str
    demonstrations_id: str
    job_id: str
    task: str
    backbone_hash: str
    metadata: dict[str, Any]
    size_bytes: int
    created_at: float

    @classmethod
    def of(cls, r: AdapterRecord) -> "AdapterPublic":
        return cls(**{k: getattr(r, k) for k in cls.model_fields})


class SessionCreate(_Strict):
    adapter_id: str


class SessionSpecPublic(BaseModel):
    """What every observation must hold (the gRPC SessionSpec, field for field)."""

    embodiment_id: str
    task: str
    nq: int
    nv: int
    extras_dim: int
    actuators: list[str]
    ctrl_low: list[float]
    ctrl_high: list[float]

    @classmethod
    def of(cls, spec: EmbodimentSpec, task: str, embodiment_id: str) -> "SessionSpecPublic":
        return cls(
            embodiment_id=embodiment_id,
            task=task,
            nq=spec.nq,
            nv=spec.nv,
            extras_dim=spec.extras_dim,
            actuators=[a.name for a in spec.actuators],
            ctrl_low=[a.ctrlrange[0] for a in spec.actuators],
            ctrl_high=[a.ctrlrange[1] for a in spec.actuators],
        )


class SessionPublic(BaseModel):
    session_id: str
    adapter_id: str
    spec: SessionSpecPublic

    @classmethod
    def of(cls, s: Session) -> "SessionPublic":
        spec = SessionSpecPublic.of(s.spec, s.task, s.embodiment_id)
        return cls(session_id=s.id, adapter_id=s.adapter_id, spec=spec)


class ActRequest(_Strict):
    qpos: list[float]
    qvel: list[float]
    extras: list[float] | None = None
    reset: bool = False


class ActResponse(BaseModel):
    action: list[float]
    step: int
    server_time_ms: float


class ErrorBody(BaseModel):
    type: str
    message: str


class ErrorResponse(BaseModel):
    error: ErrorBody
