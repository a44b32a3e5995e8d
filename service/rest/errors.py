"""The REST transport's one error handler: the status comes from service/errors.py's table."""

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from metacontroller.model.errors import InvalidInputError, MetaControllerError
from metacontroller.service.errors import status_for

log = logging.getLogger(__name__)


def error_response(error: BaseException) -> JSONResponse:
    status, _ = status_for(error)
    if isinstance(error, MetaControllerError):
        body = {"type": type(error).__name__, "message": error.message}
    else:
        body = {"type": "InternalError", "message": "internal server error"}
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return JSONResponse({"error": body}, status_code=status, headers=headers)


def _validation_message(error: RequestValidationError) -> str:
    parts = []
    for item in error.errors()[:5]:
        where = ".".join(str(p) for p in item.get("loc", ()) if p != "body")
        parts.append(f"{where or 'body'}: {item.get('msg', 'invalid')}")
    return "; ".join(parts)


def install_error_handlers(app: FastAPI) -> None:
    async def domain(_: Request, error: Exception) -> JSONResponse:
        return error_response(error)

    async def validation(_: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, RequestValidationError)
        return error_response(InvalidInputError(_validation_message(error)))

    async def unexpected(_: Request, error: Exception) -> JSONResponse:
        log.exception("unhandled error", exc_info=error)
        return error_response(error)

    app.add_exception_handler(MetaControllerError, domain)
    app.add_exception_handler(RequestValidationError, validation)
    app.add_exception_handler(Exception, unexpected)
