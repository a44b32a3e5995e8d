"""/v1/adapters: list, metadata, weights download, delete."""

from fastapi import APIRouter, status
from fastapi.responses import FileResponse, Response

from metacontroller.service.rest.deps import CoreDep, OwnerDep
from metacontroller.service.rest.schemas import AdapterPublic

router = APIRouter(prefix="/v1/adapters", tags=["adapters"])


@router.get("", response_model=list[AdapterPublic], operation_id="list_adapters")
def list_adapters(core: CoreDep, owner: OwnerDep) -> list[AdapterPublic]:
    return [AdapterPublic.of(r) for r in core.list_adapters(owner)]


@router.get("/{adapter_id}", response_model=AdapterPublic, operation_id="get_adapter")
def get_adapter(adapter_id: str, core: CoreDep, owner: OwnerDep) -> AdapterPublic:
    return AdapterPublic.of(core.get_adapter(owner, adapter_id))


@router.get(
    "/{adapter_id}/weights",
    response_class=FileResponse,
    operation_id="download_adapter_weights",
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download_adapter_weights(adapter_id: str, core: CoreDep, owner: OwnerDep) -> FileResponse:
    path = core.adapter_file(owner, adapter_id)
    return FileResponse(path, media_type="application/octet-stream", filename=f"{adapter_id}.safetensors")


@router.delete("/{adapter_id}", status_code=status.HTTP_204_NO_CONTENT, operation_id="delete_adapter")
def delete_adapter(adapter_id: str, core: CoreDep, owner: OwnerDep) -> Response:
    core.delete_adapter(owner, adapter_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
