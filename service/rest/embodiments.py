"""/v1/embodiments and their demonstrations."""

from typing import Any

from fastapi import APIRouter, Request, status
from pydantic import BaseModel, ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from metacontroller.model.errors import InvalidInputError
from metacontroller.service.rest.deps import CoreDep, OwnerDep
from metacontroller.service.rest.schemas import (
    DemonstrationsCreate,
    DemonstrationsPublic,
    EmbodimentCreate,
    EmbodimentPublic,
)

router = APIRouter(prefix="/v1/embodiments", tags=["embodiments"])

MAX_FORM_FIELDS = 8


def _either(json_schema: str, form: dict[str, Any]) -> dict[str, Any]:
    """OpenAPI: the body is JSON or a multipart form."""
    return {
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {"schema": {"$ref": f"#/components/schemas/{json_schema}"}},
                "multipart/form-data": {"schema": {"type": "object", "properties": form}},
            },
        }
    }


def _is_json(request: Request) -> bool:
    return request.headers.get("content-type", "").split(";")[0].strip() == "application/json"


async def _json_body(request: Request, model: type[BaseModel]) -> Any:
    try:
        return model.model_validate_json(await request.body())
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "body"
        raise InvalidInputError(f"{where}: {first['msg']}") from None


async def _form(request: Request, max_bytes: int) -> dict[str, Any]:
    if not request.headers.get("content-type", "").startswith("multipart/form-data"):
        raise InvalidInputError("send application/json or multipart/form-data")
    form = await request.form(max_files=2, max_fields=MAX_FORM_FIELDS, max_part_size=max_bytes)
    out: dict[str, Any] = {}
    for key, value in form.items():
        out[key] = await value.read() if isinstance(value, UploadFile) else value
    return out


def _int(value: Any, name: str) -> int:
    try:
        return int(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be an integer, got {value!r}") from None


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=EmbodimentPublic,
    operation_id="register_embodiment",
    openapi_extra=_either(
        "EmbodimentCreate",
        {
            "mjcf": {"type": "string", "format": "binary"},
            "name": {"type": "string"},
            "extras_dim": {"type": "integer"},
        },
    ),  # fmt: skip
)
async def register_embodiment(request: Request, core: CoreDep, owner: OwnerDep) -> EmbodimentPublic:
    if _is_json(request):
        body = await _json_body(request, EmbodimentCreate)
        mjcf, name, extras_dim = body.mjcf, body.name, body.extras_dim
    else:
        form = await _form(request, core.settings.max_mjcf_bytes)
        if "mjcf" not in form:
            raise InvalidInputError("the multipart form needs a file field 'mjcf'")
        mjcf, name, extras_dim = (
            form["mjcf"],
            str(form.get("name", "")),
            _int(form.get("extras_dim", 0), "extras_dim"),
        )
    record = await run_in_threadpool(core.register_embodiment, owner, mjcf, name, extras_dim)
    return EmbodimentPublic.of(record)


@router.get("", response_model=list[EmbodimentPublic], operation_id="list_embodiments")
def list_embodiments(core: CoreDep, owner: OwnerDep) -> list[EmbodimentPublic]:
    return [EmbodimentPublic.of(r) for r in core.list_embodiments(owner)]


@router.get("/{embodiment_id}", response_model=EmbodimentPublic, operation_id="get_embodiment")
def get_embodiment(embodiment_id: str, core: CoreDep, owner: OwnerDep) -> EmbodimentPublic:
    return EmbodimentPublic.of(core.get_embodiment(owner, embodiment_id))


@router.post(
    "/{embodiment_id}/demonstrations",
    status_code=status.HTTP_201_CREATED,
    response_model=DemonstrationsPublic,
    operation_id="upload_demonstrations",
    openapi_extra=_either(
        "DemonstrationsCreate", {"file": {"type": "string", "format": "binary"}, "task": {"type": "string"}}
    ),
)
async def upload_demonstrations(
    embodiment_id: str, request: Request, core: CoreDep, owner: OwnerDep
) -> DemonstrationsPublic:
    if _is_json(request):
        body = await _json_body(request, DemonstrationsCreate)
        data: Any = [t.model_dump(exclude_none=True) for t in body.trajectories]
        task = body.task
    else:
        form = await _form(request, core.settings.max_upload_bytes)
        if not isinstance(form.get("file"), bytes):
            raise InvalidInputError("the multipart form needs an NPZ file field 'file'")
        data, task = form["file"], str(form.get("task", ""))
    record = await run_in_threadpool(core.upload_demonstrations, owner, embodiment_id, data, task)
    return DemonstrationsPublic.of(record)


@router.get(
    "/{embodiment_id}/demonstrations",
    response_model=list[DemonstrationsPublic],
    operation_id="list_demonstrations",
)
def list_demonstrations(embodiment_id: str, core: CoreDep, owner: OwnerDep) -> list[DemonstrationsPublic]:
    return [DemonstrationsPublic.of(r) for r in core.list_demonstrations(owner, embodiment_id)]
