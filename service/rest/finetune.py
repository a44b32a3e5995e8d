"""/v1/finetune/jobs: create, list, get, cancel, events (OpenAI-like)."""

from fastapi import APIRouter, Query, status

from metacontroller.service.rest.deps import CoreDep, OwnerDep
from metacontroller.service.rest.schemas import JobCreate, JobEventPublic, JobPublic

router = APIRouter(prefix="/v1/finetune/jobs", tags=["finetune"])


@router.post("", status_code=status.HTTP_201_CREATED, response_model=JobPublic, operation_id="create_job")
def create_job(body: JobCreate, core: CoreDep, owner: OwnerDep) -> JobPublic:
    record = core.create_job(
        owner, body.embodiment_id, body.demonstrations_id, body.task, body.hyperparameters.model_dump()
    )
    return JobPublic.of(record)


@router.get("", response_model=list[JobPublic], operation_id="list_jobs")
def list_jobs(core: CoreDep, owner: OwnerDep) -> list[JobPublic]:
    return [JobPublic.of(r) for r in core.list_jobs(owner)]


@router.get("/{job_id}", response_model=JobPublic, operation_id="get_job")
def get_job(job_id: str, core: CoreDep, owner: OwnerDep) -> JobPublic:
    return JobPublic.of(core.get_job(owner, job_id))


@router.post("/{job_id}/cancel", response_model=JobPublic, operation_id="cancel_job")
def cancel_job(job_id: str, core: CoreDep, owner: OwnerDep) -> JobPublic:
    return JobPublic.of(core.cancel_job(owner, job_id))


@router.get("/{job_id}/events", response_model=list[JobEventPublic], operation_id="list_job_events")
def list_job_events(
    job_id: str,
    core: CoreDep,
    owner: OwnerDep,
    after: int = Query(0, ge=0, description="Only events after seq"),
) -> list[JobEventPublic]:
    return [JobEventPublic.of(e) for e in core.job_events(owner, job_id, after)]
