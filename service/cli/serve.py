"""Run the REST + gRPC server (settings also from METACONTROLLER_* variables and a TOML config file)."""

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Args:
    host: str | None = None
    """Interface to bind (default 127.0.0.1)."""
    http_port: int | None = None
    """REST port (default 8000; 0 picks a free port)."""
    grpc_port: int | None = None
    """gRPC port (default 50051; 0 picks a free port)."""
    data_dir: Path | None = None
    """Where the database, demonstrations and adapters live."""
    api_key: tuple[str, ...] = ()
    """Accepted API key (repeat for several); none: no authentication."""
    backbone: str | None = None
    """`shipped` (default when committed), `random` (untrained, the fallback) or a backbone directory."""
    config: Path | None = None
    """TOML file with any Settings field (flags and environment variables override it)."""


def run(args: Args) -> int:
    import logging
    import signal
    import threading

    from metacontroller.service.app import Server
    from metacontroller.service.settings import load_settings

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    overrides = {
        "host": args.host,
        "http_port": args.http_port,
        "grpc_port": args.grpc_port,
        "data_dir": args.data_dir,
        "backbone": args.backbone,
        "api_keys": args.api_key or None,
    }
    settings = load_settings(args.config, **{k: v for k, v in overrides.items() if v is not None})
    server = Server(settings).start()
    host = settings.host
    print(f"REST http://{host}:{server.http_port}  gRPC {host}:{server.grpc_port}", flush=True)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    done.wait()
    server.stop()
    return 0
