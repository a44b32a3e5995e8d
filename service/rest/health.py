"""Liveness, readiness and Prometheus metrics."""

from fastapi import APIRouter
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from metacontroller.service.rest.deps import CoreDep, OwnerDep

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz")
def healthz() -> dict[str, str]:
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz")
def readyz(core: CoreDep) -> JSONResponse:
    ready = core.backbone.ready
    return JSONResponse({"status": core.backbone.status}, status_code=200 if ready else 503)


@router.get("/metrics", operation_id="metrics", response_class=Response)
def metrics(core: CoreDep, _: OwnerDep) -> Response:
    return Response(core.metrics.exposition(), media_type=CONTENT_TYPE_LATEST)
