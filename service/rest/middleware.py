"""ASGI middleware: body size limit, bounded concurrency, request metrics. Errors go through the one table."""

import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from metacontroller.service.errors import PayloadTooLargeError, ResourceExhaustedError
from metacontroller.service.metrics import Metrics
from metacontroller.service.rest.errors import error_response

UNLIMITED_PATHS = ("/healthz", "/readyz", "/metrics")
"""Probes and scrapes are never refused for load: they must answer when the server is busiest."""


class BodyLimit:
    """Refuse bodies over `limit` bytes: by Content-Length up front, else while they stream in."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            error = PayloadTooLargeError(f"request body is {int(length)} bytes; the limit is {self.limit}")
            await error_response(error)(scope, receive, send)
            return
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > self.limit:
                raise PayloadTooLargeError(f"request body exceeds the limit of {self.limit} bytes")
            return message

        await self.app(scope, limited, send)


class ConcurrencyLimit:
    """At most `limit` requests in flight; the next one gets 429 at once rather than queueing unboundedly."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit
        self.in_flight = 0  # the event loop is single-threaded: no lock needed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in UNLIMITED_PATHS:
            await self.app(scope, receive, send)
            return
        if self.in_flight >= self.limit:
            error = ResourceExhaustedError(f"{self.limit} requests are in flight; retry later")
            await error_response(error)(scope, receive, send)
            return
        self.in_flight += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.in_flight -= 1


class RequestMetrics:
    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = 500
        started = time.perf_counter()

        async def record(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, record)
        finally:
            endpoint = scope.get("endpoint")
            operation = getattr(endpoint, "__name__", "unmatched")
            self.metrics.request_seconds.labels("rest", operation, str(status)).observe(
                time.perf_counter() - started
            )
