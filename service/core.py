"""The transport-neutral data plane: every operation the REST routes and the gRPC servicer expose.

Each method takes the caller's `owner` (from `authenticate`) and either returns a storage record or raises
a MetaControllerError; the transports only convert. Nothing here knows about HTTP or gRPC.
"""

import secrets
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from metacontroller.model.data.format import save
from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.embodiment.sandbox import CompileLimits, check_compiles_within
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.policy import AdapterRuntime, step_together
from metacontroller.service.auth import Authenticator
from metacontroller.service.batching import StepBatcher
from metacontroller.service.demos import DemoLimits, build_trajectories, parse_npz
from metacontroller.service.errors import (
    ConflictError,
    NotFoundError,
    PayloadTooLargeError,
    ResourceExhaustedError,
)
from metacontroller.service.jobs import JobRunner
from metacontroller.service.metrics import Metrics
from metacontroller.service.runtime import AdapterCache, BackboneHolder, Session, SessionTable
from metacontroller.service.settings import Settings
from metacontroller.service.stores.base import BlobStore, JobStore, RegistryStore
from metacontroller.service.stores.records import (
    ACTIVE_STATUSES,
    AdapterRecord,
    DemonstrationsRecord,
    EmbodimentRecord,
    JobEvent,
    JobRecord,
)
from metacontroller.service.training import (
    adapter_key,
    config_from,
    demonstrations_key,
    load_adapter,
    load_demonstrations,
)

SESSION_BUSY_SECONDS = 5.0
"""How long an act waits for another act on the same session (sessions are sequential by nature)."""


def new_id(prefix: str) -> str:
    return f"{prefix}_{secrets.token_hex(8)}"


@dataclass(frozen=True)
class LoadedAdapter:
    runtime: AdapterRuntime
    batcher: StepBatcher | None
    """None: batching is off."""


@dataclass(frozen=True)
class StepResult:
    action: np.ndarray  # (nu,)
    step: int
    server_time_ms: float


class Core:
    def __init__(
        self,
        settings: Settings,
        registry: RegistryStore,
        jobs: JobStore,
        blobs: BlobStore,
        runner: JobRunner,
        backbone: BackboneHolder,
    ) -> None:
        self.settings = settings
        self.registry = registry
        self.jobs = jobs
        self.blobs = blobs
        self.runner = runner
        self.backbone = backbone
        self.auth = Authenticator(settings.api_keys)
        self.sessions = SessionTable(settings.max_sessions, settings.session_idle_seconds)
        self.adapters = AdapterCache(settings.adapter_cache_size)
        self.metrics = Metrics(jobs.count_jobs, lambda: len(self.sessions))
        self.compile_limits = CompileLimits(settings.mjcf_compile_seconds, settings.mjcf_compile_memory_bytes)
        self.demo_limits = DemoLimits(
            max_trajectories=settings.max_trajectories,
            min_steps=settings.min_trajectory_steps,
            max_steps=settings.max_trajectory_steps,
            max_bytes=settings.max_upload_bytes,
        )

    def authenticate(self, authorization: str | None) -> str:
        return self.auth.owner(authorization)

    # --- embodiments ------------------------------------------------------------------------------------
    def register_embodiment(self, owner: str, mjcf: str | bytes, name: str = "", extras_dim: int = 0):
        size = len(mjcf.encode() if isinstance(mjcf, str) else mjcf)
        if size > self.settings.max_mjcf_bytes:
            raise PayloadTooLargeError(f"MJCF is {size} bytes; the limit is {self.settings.max_mjcf_bytes}")
        # First in a child process: an MJCF that would exhaust this one's memory or time fails there.
        check_compiles_within(mjcf, self.compile_limits)
        spec = EmbodimentSpec.from_mjcf(mjcf, name=name, extras_dim=extras_dim)
        record = EmbodimentRecord(new_id("emb"), owner, spec.name, spec.to_dict(), time.time())
        self.registry.add_embodiment(record)
        return record

    def get_embodiment(self, owner: str, id: str) -> EmbodimentRecord:
        record = self.registry.get_embodiment(owner, id)
        if record is None:
            raise NotFoundError(f"no embodiment {id!r}")
        return record

    def list_embodiments(self, owner: str) -> list[EmbodimentRecord]:
        return self.registry.list_embodiments(owner)

    def spec(self, owner: str, embodiment_id: str) -> EmbodimentSpec:
        return EmbodimentSpec.from_dict(self.get_embodiment(owner, embodiment_id).spec)

    # --- demonstrations ---------------------------------------------------------------------------------
    def upload_demonstrations(
        self,
        owner: str,
        embodiment_id: str,
        trajectories: bytes | Sequence[Mapping[str, Any]],
        task: str = "",
    ) -> DemonstrationsRecord:
        """`trajectories`: NPZ bytes of stacked arrays, or per-trajectory dicts of arrays."""
        spec = self.spec(owner, embodiment_id)
        raw = (
            parse_npz(trajectories, spec, self.demo_limits)
            if isinstance(trajectories, bytes)
            else trajectories
        )
        task = task or "default"
        validated = build_trajectories(raw, spec, task, self.demo_limits)
        id = new_id("demo")

        def write(folder: Path) -> None:
            for i, trajectory in enumerate(validated):
                save(trajectory, folder / f"{i:05d}.npz")

        self.blobs.write_tree(demonstrations_key(id), write)
        record = DemonstrationsRecord(
            id=id,
            owner=owner,
            embodiment_id=embodiment_id,
            task=task,
            trajectories=len(validated),
            steps=sum(len(t) for t in validated),
            created_at=time.time(),
        )
        self.registry.add_demonstrations(record)
        return record

    def get_demonstrations(self, owner: str, id: str) -> DemonstrationsRecord:
        record = self.registry.get_demonstrations(owner, id)
        if record is None:
            raise NotFoundError(f"no demonstrations {id!r}")
        return record

    def list_demonstrations(self, owner: str, embodiment_id: str) -> list[DemonstrationsRecord]:
        self.get_embodiment(owner, embodiment_id)
        return self.registry.list_demonstrations(owner, embodiment_id)

    # --- fine-tuning jobs -------------------------------------------------------------------------------
    def create_job(
        self,
        owner: str,
        embodiment_id: str,
        demonstrations_id: str,
        task: str | None = None,
        hyperparameters: Mapping[str, Any] | None = None,
    ) -> JobRecord:
        self.get_embodiment(owner, embodiment_id)
        demos = self.get_demonstrations(owner, demonstrations_id)
        if demos.embodiment_id != embodiment_id:
            raise InvalidInputError(
                f"demonstrations {demonstrations_id!r} belong to embodiment {demos.embodiment_id!r}, "
                f"not {embodiment_id!r}"
            )
        params = {k: v for k, v in (hyperparameters or {}).items() if v is not None}
        config = config_from(params)  # validates now, so a bad value is a 422 rather than a failed job
        if config.steps > self.settings.max_finetune_steps:
            raise InvalidInputError(
                f"steps must be at most {self.settings.max_finetune_steps}, got {config.steps}"
            )
        hidden = self.backbone.get().config.hidden if self.backbone.ready else None
        if hidden is not None and config.lora_rank is not None and config.lora_rank > hidden:
            raise InvalidInputError(f"lora_rank must be at most the backbone's hidden size {hidden}, "
                                    f"got {config.lora_rank}")  # fmt: skip
        active = sum(self.jobs.count_jobs(ACTIVE_STATUSES).values())
        if active >= self.settings.max_queued_jobs:
            raise ResourceExhaustedError(f"{active} jobs are queued or running; retry later")
        record = JobRecord(
            id=new_id("job"),
            owner=owner,
            embodiment_id=embodiment_id,
            demonstrations_id=demonstrations_id,
            task=task or demos.task,
            hyperparameters={
                "steps": config.steps,
                "learning_rate": config.learning_rate,
                "lora_rank": config.lora_rank,
                "batch_size": config.batch_size,
            },
            status="queued",
            created_at=time.time(),
        )
        self.jobs.add_job(record)
        self.jobs.add_event(record.id, "status", {"status": "queued"})
        self.runner.notify()
        return record

    def get_job(self, owner: str, id: str) -> JobRecord:
        record = self.jobs.get_job(owner, id)
        if record is None:
            raise NotFoundError(f"no fine-tuning job {id!r}")
        return record

    def list_jobs(self, owner: str) -> list[JobRecord]:
        return self.jobs.list_jobs(owner)

    def cancel_job(self, owner: str, id: str) -> JobRecord:
        record = self.jobs.request_cancel(owner, id)
        if record is None:
            raise NotFoundError(f"no fine-tuning job {id!r}")
        if record.status not in (*ACTIVE_STATUSES, "cancelled"):
            raise ConflictError(f"job {id!r} already {record.status}; it cannot be cancelled")
        return record

    def job_events(self, owner: str, id: str, after: int = 0) -> list[JobEvent]:
        self.get_job(owner, id)
        return self.jobs.events(owner, id, after)

    # --- adapters ---------------------------------------------------------------------------------------
    def list_adapters(self, owner: str) -> list[AdapterRecord]:
        return self.registry.list_adapters(owner)

    def get_adapter(self, owner: str, id: str) -> AdapterRecord:
        record = self.registry.get_adapter(owner, id)
        if record is None:
            raise NotFoundError(f"no adapter {id!r}")
        return record

    def adapter_file(self, owner: str, id: str) -> Path:
        self.get_adapter(owner, id)
        return self.blobs.path(adapter_key(id))

    def delete_adapter(self, owner: str, id: str) -> None:
        if not self.registry.delete_adapter(owner, id):
            raise NotFoundError(f"no adapter {id!r}")
        self.adapters.evict(id)
        self.sessions.remove_adapter(id)
        self.blobs.delete(adapter_key(id))

    def _load_runtime(self, record: AdapterRecord) -> LoadedAdapter:
        backbone = self.backbone.get()
        spec = self.spec(record.owner, record.embodiment_id)
        adapter = load_adapter(self.blobs, record.id, backbone.hash)
        demos = load_demonstrations(self.blobs, record.demonstrations_id)
        runtime = AdapterRuntime(backbone, adapter, spec, demos)  # encodes the demo features, once
        s = self.settings
        batcher = (
            StepBatcher(step_together, s.batch_window_ms / 1e3, s.max_batch_sessions, record.id,
                        self._observe_batch, workers=s.batch_workers)
            if s.batching
            else None
        )
        return LoadedAdapter(runtime, batcher)

    def _observe_batch(self, sessions: int, cpu_seconds: float) -> None:
        self.metrics.batch_sessions.observe(sessions)
        self.metrics.batch_cpu_seconds.observe(cpu_seconds)

    # --- sessions ---------------------------------------------------------------------------------------
    def open_session(self, owner: str, adapter_id: str) -> Session:
        record = self.get_adapter(owner, adapter_id)
        self.backbone.get()  # NotReadyError before any loading work
        loaded = self.adapters.get(adapter_id, lambda: self._load_runtime(record))
        session = Session(
            id=new_id("ses"),
            owner=owner,
            adapter_id=adapter_id,
            embodiment_id=record.embodiment_id,
            spec=loaded.runtime.spec,
            task=record.task,
            policy=loaded.runtime.new_policy(),
            batcher=loaded.batcher,
        )
        self.sessions.add(session)
        return session

    def act(
        self,
        owner: str,
        session_id: str,
        qpos: Sequence[float],
        qvel: Sequence[float],
        extras: Sequence[float] | None = None,
        reset: bool = False,
        transport: str = "rest",
    ) -> StepResult:
        session = self.sessions.get(owner, session_id)
        spec = session.spec
        frame = {
            "qpos": _frame("qpos", qpos, spec.nq),
            "qvel": _frame("qvel", qvel, spec.nv),
            "extras": _frame("extras", extras if extras is not None else (), spec.extras_dim),
        }
        if not session.lock.acquire(timeout=SESSION_BUSY_SECONDS):
            raise ResourceExhaustedError(f"session {session_id!r} is busy with another request")
        try:
            started = time.perf_counter()
            if reset:
                session.policy.reset()
                session.step = 0
            frame_extras = frame["extras"] if spec.extras_dim else None
            if session.batcher is None:
                action = session.policy.act(frame["qpos"], frame["qvel"], frame_extras)
            else:  # tokenized here, so a frame the tokenizer rejects fails only this call
                state = session.policy.observe(frame["qpos"], frame["qvel"], frame_extras)
                action = session.policy.decode(session.batcher.step(session.policy, state))
            step = session.step
            session.step += 1
            seconds = time.perf_counter() - started
        finally:
            session.lock.release()
        self.metrics.step_seconds.labels(transport).observe(seconds)
        return StepResult(
            action=np.asarray(action, dtype=np.float64), step=step, server_time_ms=seconds * 1e3
        )

    def close_session(self, owner: str, session_id: str) -> None:
        session = self.sessions.get(owner, session_id)
        self.sessions.remove(owner, session_id)
        if session.batcher is not None:
            session.batcher.forget(session.policy)


def _frame(name: str, values: Sequence[float], width: int) -> np.ndarray:
    """One observation field: exactly `width` finite numbers, or an error that names the field."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a list of {width} numbers") from None
    if array.shape != (width,):
        raise InvalidInputError(f"{name} has {array.size} values; this session needs {width}")
    if not np.isfinite(array).all():
        raise InvalidInputError(f"{name}[{int(np.argwhere(~np.isfinite(array))[0, 0])}] is not finite")
    return array
