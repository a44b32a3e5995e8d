"""The FastAPI application factory."""

from fastapi import FastAPI

from metacontroller.service.core import Core
from metacontroller.service.rest import adapters, embodiments, finetune, health, sessions
from metacontroller.service.rest.errors import install_error_handlers
from metacontroller.service.rest.middleware import BodyLimit, ConcurrencyLimit, RequestMetrics


def create_app(core: Core) -> FastAPI:
    app = FastAPI(
        title="Meta-Controller",
        version="1",
        description="Register a robot (MJCF), upload demonstrations, fine-tune an adapter, stream actions.",
    )
    app.state.core = core
    for module in (embodiments, finetune, adapters, sessions, health):
        app.include_router(module.router)
    install_error_handlers(app)
    # Outermost last: metrics see every request, including those the limits refuse.
    app.add_middleware(BodyLimit, limit=core.settings.max_upload_bytes)
    app.add_middleware(ConcurrencyLimit, limit=core.settings.max_concurrent_requests)
    app.add_middleware(RequestMetrics, metrics=core.metrics)
    return app
