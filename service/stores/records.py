"""Storage records: what the stores keep. The REST wire schemas (service/rest/schemas.py) are separate."""

from dataclasses import dataclass, field
from typing import Any, Literal

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
ACTIVE_STATUSES: tuple[JobStatus, ...] = ("queued", "running")
JOB_STATUSES: tuple[JobStatus, ...] = ("queued", "running", "succeeded", "failed", "cancelled")


@dataclass(frozen=True)
class EmbodimentRecord:
    id: str
    owner: str
    name: str
    spec: dict[str, Any]
    """`EmbodimentSpec.to_dict()`."""
    created_at: float


@dataclass(frozen=True)
class DemonstrationsRecord:
    id: str
    owner: str
    embodiment_id: str
    task: str
    trajectories: int
    steps: int
    """Total control steps over all trajectories."""
    created_at: float


@dataclass(frozen=True)
class JobRecord:
    id: str
    owner: str
    embodiment_id: str
    demonstrations_id: str
    task: str
    hyperparameters: dict[str, Any]
    status: JobStatus
    created_at: float
    progress: float = 0.0
    """Fraction of the steps done, in [0, 1]."""
    adapter_id: str | None = None
    error: str | None = None
    attempts: int = 0
    """How many times a worker has started this job."""
    cancel_requested: bool = False
    started_at: float | None = None
    finished_at: float | None = None


@dataclass(frozen=True)
class JobEvent:
    job_id: str
    seq: int
    created_at: float
    kind: str
    """`status`, `progress` (with step/total/loss) or `message`."""
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AdapterRecord:
    id: str
    owner: str
    embodiment_id: str
    demonstrations_id: str
    job_id: str
    task: str
    backbone_hash: str
    metadata: dict[str, Any]
    size_bytes: int
    created_at: float
