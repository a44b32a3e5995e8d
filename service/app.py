"""The whole server from settings: stores, job runner, core, REST (uvicorn) and gRPC; start and stop."""

import logging
import socket
import threading
import time

import torch
import uvicorn
from grpc_health.v1 import health

from metacontroller.service.core import Core
from metacontroller.service.grpc_server import create_server, set_serving
from metacontroller.service.jobs import ThreadJobRunner
from metacontroller.service.rest.app import create_app
from metacontroller.service.runtime import BackboneHolder
from metacontroller.service.settings import Settings
from metacontroller.service.stores.files import FileBlobStore
from metacontroller.service.stores.sqlite import SqliteStore
from metacontroller.service.training import FinetuneExecutor, remove_orphans

log = logging.getLogger(__name__)

STARTUP_SECONDS = 30.0


class Server:
    """Embedded deployment: SQLite + files under `data_dir`, an in-process job runner, both transports."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        if settings.torch_threads:
            torch.set_num_threads(settings.torch_threads)
        self.store = SqliteStore(settings.data_dir / "registry.sqlite3")
        self.blobs = FileBlobStore(settings.data_dir / "blobs")
        self.backbone = BackboneHolder(settings.backbone)
        executor = FinetuneExecutor(self.store, self.store, self.blobs, self.backbone)
        self.runner = ThreadJobRunner(self.store, executor, settings.job_workers, settings.job_max_attempts)
        self.core = Core(settings, self.store, self.store, self.blobs, self.runner, self.backbone)
        self.health = health.HealthServicer()
        self.grpc, self.grpc_port = create_server(
            self.core, f"{settings.host}:{settings.grpc_port}", self.health
        )
        # Bind the REST socket here, so the port is known (and taken) before anything starts.
        self._socket = socket.create_server((settings.host, settings.http_port))
        # Accepted sockets inherit this: without it, Nagle + delayed ACK add ~40 ms to every small response.
        self._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.http_port: int = self._socket.getsockname()[1]
        config = uvicorn.Config(
            create_app(self.core), log_level="warning", lifespan="off", timeout_graceful_shutdown=5
        )
        self._uvicorn = uvicorn.Server(config)
        self._http_thread = threading.Thread(target=self._serve_http, name="rest", daemon=True)

    def _serve_http(self) -> None:
        self._uvicorn.run(sockets=[self._socket])

    def _load_backbone(self) -> None:
        self.backbone.load()
        set_serving(self.health, self.backbone.ready)

    def start(self) -> "Server":
        # Before any writer runs: a killed process may have left temporaries and unpublished adapters.
        self.blobs.remove_temporaries()
        remove_orphans(self.store, self.blobs)
        threading.Thread(target=self._load_backbone, name="backbone-loader", daemon=True).start()
        self.runner.start()
        self.grpc.start()
        self._http_thread.start()
        deadline = time.monotonic() + STARTUP_SECONDS
        while not self._uvicorn.started:
            if not self._http_thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the REST server did not start")
            time.sleep(0.01)
        log.info("serving REST on %s:%d, gRPC on %s:%d", self.settings.host, self.http_port,
                 self.settings.host, self.grpc_port)  # fmt: skip
        return self

    def stop(self, grace: float = 5.0) -> None:
        """Stop taking requests, let in-flight ones finish, put running jobs back in the queue."""
        self._uvicorn.should_exit = True
        stopped = self.grpc.stop(grace)
        self._http_thread.join(grace + 5)
        stopped.wait(grace + 1)
        self.runner.stop(grace)
        self.store.close()
        self._socket.close()
