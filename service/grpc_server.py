"""The gRPC transport: the Controller servicer (thin over Core), health, reflection, one error handler."""

import logging
import time
from collections.abc import Callable, Iterator
from concurrent import futures
from typing import Any

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from metacontroller.model.errors import MetaControllerError
from metacontroller.service.core import Core
from metacontroller.service.errors import status_for
from metacontroller.service.runtime import Session
from metacontroller.v1 import controller_pb2, controller_pb2_grpc

log = logging.getLogger(__name__)

SERVICE_NAME = controller_pb2.DESCRIPTOR.services_by_name["Controller"].full_name


def _abort(context: grpc.ServicerContext, error: BaseException) -> None:
    """The one place gRPC status codes are chosen (from service/errors.py's table)."""
    _, code = status_for(error)
    if isinstance(error, MetaControllerError):
        context.abort(code, error.message)
    log.exception("unhandled error in a gRPC call", exc_info=error)
    context.abort(code, "internal server error")


def _handled(method: Callable) -> Callable:
    def wrapper(self: "ControllerServicer", request: Any, context: grpc.ServicerContext) -> Any:
        try:
            return method(self, request, context)
        except Exception as e:
            if isinstance(e, grpc.RpcError) or context.code() is not None:
                raise
            _abort(context, e)

    wrapper.__name__ = method.__name__
    return wrapper


def session_spec(session: Session) -> controller_pb2.SessionSpec:
    spec = session.spec
    return controller_pb2.SessionSpec(
        embodiment_id=session.embodiment_id,
        task=session.task,
        nq=spec.nq,
        nv=spec.nv,
        extras_dim=spec.extras_dim,
        actuators=[a.name for a in spec.actuators],
        ctrl_low=[a.ctrlrange[0] for a in spec.actuators],
        ctrl_high=[a.ctrlrange[1] for a in spec.actuators],
    )


def _owner(core: Core, context: grpc.ServicerContext) -> str:
    metadata = dict(context.invocation_metadata())
    return core.authenticate(metadata.get("authorization"))


class ControllerServicer(controller_pb2_grpc.ControllerServicer):
    def __init__(self, core: Core) -> None:
        self.core = core

    @_handled
    def CreateSession(self, request, context):
        session = self.core.open_session(_owner(self.core, context), request.adapter_id)
        return controller_pb2.CreateSessionResponse(session_id=session.id, spec=session_spec(session))

    @_handled
    def CloseSession(self, request, context):
        self.core.close_session(_owner(self.core, context), request.session_id)
        return controller_pb2.CloseSessionResponse()

    def StreamActions(self, request_iterator: Iterator, context: grpc.ServicerContext) -> Iterator:
        try:
            owner = _owner(self.core, context)
            session_id = ""
            for frame in request_iterator:
                # The first frame names the session; later frames may repeat it (or leave it empty).
                session_id = session_id or frame.session_id
                if frame.session_id and frame.session_id != session_id:
                    message = f"session_id changed mid-stream from {session_id!r} to {frame.session_id!r}"
                    context.abort(grpc.StatusCode.INVALID_ARGUMENT, message)
                result = self.core.act(
                    owner, session_id, frame.qpos, frame.qvel, frame.extras, frame.reset, transport="grpc"
                )
                yield controller_pb2.Action(
                    action=result.action.tolist(), step=result.step, server_time_ms=result.server_time_ms
                )
        except Exception as e:
            if isinstance(e, grpc.RpcError) or context.code() is not None:
                raise
            _abort(context, e)


class _RequestMetrics(grpc.ServerInterceptor):
    """Latency of every unary RPC (a stream's steps go to the step histogram instead)."""

    def __init__(self, core: Core) -> None:
        self.core = core

    def intercept_service(self, continuation, handler_call_details):
        handler = continuation(handler_call_details)
        if handler is None:
            return None
        operation = handler_call_details.method.rsplit("/", 1)[-1]
        histogram = self.core.metrics.request_seconds

        def timed(behavior):
            def unary(request, context):
                started = time.perf_counter()
                try:
                    return behavior(request, context)
                finally:
                    code = context.code() or grpc.StatusCode.OK
                    histogram.labels("grpc", operation, code.name).observe(time.perf_counter() - started)

            return unary

        if handler.unary_unary:
            return grpc.unary_unary_rpc_method_handler(
                timed(handler.unary_unary), handler.request_deserializer, handler.response_serializer
            )
        return handler


def create_server(
    core: Core, address: str, health_servicer: health.HealthServicer | None = None
) -> tuple[grpc.Server, int]:
    """Build (not start) the server; returns it and the bound port (`address` may end in `:0`).

    Health (`grpc.health.v1`, no key needed, like /readyz) reports NOT_SERVING until `set_serving`."""
    settings = core.settings
    workers = settings.grpc_workers or settings.max_concurrent_requests
    options = [
        ("grpc.max_receive_message_length", settings.grpc_max_message_bytes),
        ("grpc.max_send_message_length", settings.grpc_max_message_bytes),
    ]
    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="grpc"),
        options=options,
        # Beyond this many RPCs in flight, new calls get RESOURCE_EXHAUSTED from gRPC itself.
        maximum_concurrent_rpcs=settings.max_concurrent_requests,
        interceptors=[_RequestMetrics(core)],
    )
    controller_pb2_grpc.add_ControllerServicer_to_server(ControllerServicer(core), server)
    health_servicer = health_servicer or health.HealthServicer()
    set_serving(health_servicer, False)
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable_server_reflection((SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    port = server.add_insecure_port(address)
    if port == 0:
        raise OSError(f"could not bind gRPC to {address}")
    return server, port


def set_serving(health_servicer: health.HealthServicer, serving: bool) -> None:
    status = health_pb2.HealthCheckResponse.SERVING if serving else health_pb2.HealthCheckResponse.NOT_SERVING
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, status)
