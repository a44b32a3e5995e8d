"""Dependencies shared by the routers: the core, and the authenticated owner of the request."""

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from metacontroller.service.core import Core

_bearer = HTTPBearer(auto_error=False)  # declares the scheme in OpenAPI; Core decides what is required


def get_core(request: Request) -> Core:
    return request.app.state.core


def get_owner(request: Request, _: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> str:
    return get_core(request).authenticate(request.headers.get("authorization"))


CoreDep = Annotated[Core, Depends(get_core)]
OwnerDep = Annotated[str, Depends(get_owner)]
