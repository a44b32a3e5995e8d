"""Deployment settings: one typed object, built by `load_settings` (never at import time).

Precedence, highest first: explicit overrides (the CLI's flags, a test's arguments), `METACONTROLLER_*`
environment variables, a TOML config file, the defaults below.
"""

import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

CONFIG_FILE_ENV = "METACONTROLLER_CONFIG"


def default_backbone() -> str:
    """`shipped` once the project's meta-trained backbone is committed, else `random` (untrained)."""
    from metacontroller.model.weights import SHIPPED  # lazy: torch is not needed to build settings

    return "shipped" if (SHIPPED / "config.json").exists() else "random"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="METACONTROLLER_", extra="forbid", frozen=True)

    host: str = "127.0.0.1"
    """Interface both servers bind."""
    http_port: int = Field(8000, ge=0, le=65535)
    """REST port (0: any free port, reported once bound)."""
    grpc_port: int = Field(50051, ge=0, le=65535)
    """gRPC port (0: any free port)."""
    data_dir: Path = Path("metacontroller-data")
    """SQLite database, embodiments, demonstrations and adapters live here."""
    backbone: str = Field(default_factory=default_backbone)
    """`shipped` (the committed meta-trained backbone; the default when it exists), `random` (an untrained
    small network, the default otherwise) or a backbone directory."""
    api_keys: tuple[str, ...] = ()
    """Accepted API keys (`Authorization: Bearer <key>`); empty: no authentication. Each key sees only what
    it created. From the environment: a JSON list, e.g. `METACONTROLLER_API_KEYS='["k1","k2"]'`."""

    max_mjcf_bytes: int = Field(1 << 20, gt=0)
    """Largest MJCF text accepted."""
    mjcf_compile_seconds: float = Field(10.0, gt=0)
    """Time an uploaded MJCF may take to compile, in a child process (`model/embodiment/sandbox.py`)."""
    mjcf_compile_memory_bytes: int = Field(2 << 30, ge=1 << 30)
    """Memory that child may use."""
    max_upload_bytes: int = Field(32 << 20, gt=0)
    """Largest request body (NPZ or JSON demonstrations included)."""
    max_trajectories: int = Field(64, gt=0)
    """Most trajectories in one demonstrations upload."""
    max_trajectory_steps: int = Field(5000, gt=0)
    """Longest accepted trajectory."""
    min_trajectory_steps: int = Field(10, gt=0)
    """Shortest accepted trajectory (the model's history window needs a few steps)."""
    grpc_max_message_bytes: int = Field(64 << 10, gt=0)
    """Largest gRPC message either way: an observation frame is a few hundred bytes."""
    max_concurrent_requests: int = Field(64, gt=0)
    """REST requests / gRPC calls in flight at once; beyond it 429 / RESOURCE_EXHAUSTED."""
    max_sessions: int = Field(256, gt=0)
    """Open control sessions at once."""
    session_idle_seconds: float = Field(900.0, gt=0)
    """A session unused this long is closed."""
    adapter_cache_size: int = Field(16, gt=0)
    """Adapters kept loaded (LRU), each with its demonstrations' features."""
    job_workers: int = Field(1, gt=0)
    """Fine-tuning jobs run at once by the in-process runner."""
    max_queued_jobs: int = Field(32, gt=0)
    """Queued + running jobs at once; beyond it 429."""
    job_max_attempts: int = Field(2, gt=0)
    """A job interrupted by a server stop is restarted until it has run this many times, then failed."""
    max_finetune_steps: int = Field(20000, gt=0)
    """Largest `steps` hyperparameter a job may ask for."""
    torch_threads: int = Field(1, ge=0)
    """torch intra-op threads (0: torch's default, one per core). One suits serving: a batch-1 step is too
    small to split, and on a busy machine OpenMP barrier waits made a step ~10x slower with two threads."""
    batching: bool = True
    """Step concurrent sessions of one adapter together, on one worker thread per adapter (false: every
    act runs its own batch-1 step on its request thread)."""
    batch_window_ms: float = Field(1.5, ge=0)
    """How long a batch waits for the adapter's other active sessions after its first step arrived."""
    max_batch_sessions: int = Field(32, gt=0)
    """Most sessions in one batched step."""
    batch_workers: int = Field(1, gt=0)
    """Worker threads per adapter stepping batches (at most the cores serving may use): 2 on a 2-core host
    splits 16 sessions into two batches of 8 stepped in parallel."""
    grpc_workers: int = Field(0, ge=0)
    """gRPC handler threads (0: `max_concurrent_requests`). A stream holds its thread for its whole life, so
    fewer threads than admitted calls would leave admitted calls waiting."""

    @field_validator("api_keys")
    @classmethod
    def _keys_not_blank(cls, keys: tuple[str, ...]) -> tuple[str, ...]:
        if any(not k.strip() for k in keys):
            raise ValueError("API keys must not be blank")
        return keys

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        return init_settings, env_settings, TomlConfigSettingsSource(settings_cls)


def load_settings(config_file: Path | None = None, **overrides: Any) -> Settings:
    """Settings from `overrides` > environment > `config_file` (or `$METACONTROLLER_CONFIG`) > defaults."""
    path = config_file or (Path(os.environ[CONFIG_FILE_ENV]) if os.environ.get(CONFIG_FILE_ENV) else None)
    if path is None:
        return Settings(**overrides)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    # A subclass per file: pydantic-settings reads the TOML path from the class's model_config.
    with_file = type(
        "FileSettings", (Settings,), {"model_config": {**Settings.model_config, "toml_file": path}}
    )
    return with_file(**overrides)
