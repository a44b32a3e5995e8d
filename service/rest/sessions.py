"""/v1/sessions: open a control session, act one step at a time (the gRPC stream's REST fallback), close."""

from fastapi import APIRouter, status
from fastapi.responses import Response

from metacontroller.service.rest.deps import CoreDep, OwnerDep
from metacontroller.service.rest.schemas import ActRequest, ActResponse, SessionCreate, SessionPublic

router = APIRouter(prefix="/v1/sessions", tags=["sessions"])


@router.post(
    "", status_code=status.HTTP_201_CREATED, response_model=SessionPublic, operation_id="create_session"
)
def create_session(body: SessionCreate, core: CoreDep, owner: OwnerDep) -> SessionPublic:
    return SessionPublic.of(core.open_session(owner, body.adapter_id))


@router.post("/{session_id}/act", response_model=ActResponse, operation_id="act")
def act(session_id: str, body: ActRequest, core: CoreDep, owner: OwnerDep) -> ActResponse:
    result = core.act(owner, session_id, body.qpos, body.qvel, body.extras, body.reset, transport="rest")
    return ActResponse(action=result.action.tolist(), step=result.step, server_time_ms=result.server_time_ms)


@router.delete("/{session_id}", status_code=status.HTTP_204_NO_CONTENT, operation_id="close_session")
def close_session(session_id: str, core: CoreDep, owner: OwnerDep) -> Response:
    core.close_session(owner, session_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
