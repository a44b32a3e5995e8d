"""Service-level errors and the one table that maps every error to an HTTP status and a gRPC code.

Each transport has a single handler that calls `status_for(error)`; nothing else picks status codes.
"""

import grpc

from metacontroller.model.errors import InvalidInputError, MetaControllerError


class NotFoundError(MetaControllerError):
    """No such resource, or it belongs to another API key (the two are indistinguishable on purpose)."""


class ConflictError(MetaControllerError):
    """The resource exists but is in the wrong state (e.g. cancelling a finished job)."""


class UnauthenticatedError(MetaControllerError):
    """Missing or unknown API key."""


class ResourceExhaustedError(MetaControllerError):
    """Too many concurrent requests, sessions or queued jobs: retry later."""


class PayloadTooLargeError(MetaControllerError):
    """A request body, MJCF text or stream frame is over its size limit."""


class NotReadyError(MetaControllerError):
    """The backbone is still loading."""


STATUS: dict[type[BaseException], tuple[int, grpc.StatusCode]] = {
    InvalidInputError: (422, grpc.StatusCode.INVALID_ARGUMENT),
    NotFoundError: (404, grpc.StatusCode.NOT_FOUND),
    ConflictError: (409, grpc.StatusCode.FAILED_PRECONDITION),
    UnauthenticatedError: (401, grpc.StatusCode.UNAUTHENTICATED),
    ResourceExhaustedError: (429, grpc.StatusCode.RESOURCE_EXHAUSTED),
    PayloadTooLargeError: (413, grpc.StatusCode.RESOURCE_EXHAUSTED),
    NotReadyError: (503, grpc.StatusCode.UNAVAILABLE),
    MetaControllerError: (400, grpc.StatusCode.FAILED_PRECONDITION),
}
"""Error class -> (HTTP status, gRPC code); the most specific class in an error's MRO wins."""

INTERNAL = (500, grpc.StatusCode.INTERNAL)


def status_for(error: BaseException) -> tuple[int, grpc.StatusCode]:
    for cls in type(error).__mro__:
        if cls in STATUS:
            return STATUS[cls]
    return INTERNAL
