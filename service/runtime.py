"""What serving needs in memory: the backbone (loaded in the background), an LRU cache of loaded adapters
(each with its demonstrations' features computed once), and the open control sessions."""

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.service.errors import NotFoundError, NotReadyError, ResourceExhaustedError

log = logging.getLogger(__name__)


class BackboneHolder:
    """Loads the backbone once, off the request path; `/readyz` is 503 until it is here."""

    def __init__(self, source: str) -> None:
        self.source = source
        self._backbone: Any = None
        self._error: str | None = None
        self._loaded = threading.Event()

    def load(self) -> None:
        from metacontroller.model.weights import load_backbone

        try:
            backbone = load_backbone(self.source)
        except Exception as e:  # a bad backbone must surface on /readyz, not kill the server thread silently
            log.exception("loading the backbone from %s failed", self.source)
            self._error = f"loading the backbone from {self.source!r} failed: {e}"
        else:
            self._backbone = backbone
            log.info("backbone %s loaded from %s", backbone.hash, self.source)
        self._loaded.set()

    def load_in_background(self) -> threading.Thread:
        thread = threading.Thread(target=self.load, name="backbone-loader", daemon=True)
        thread.start()
        return thread

    @property
    def ready(self) -> bool:
        return self._backbone is not None

    @property
    def status(self) -> str:
        if self.ready:
            return "ready"
        return self._error or "loading"

    def get(self) -> Any:
        if self._backbone is None:
            raise NotReadyError(f"the backbone is not loaded ({self.status})")
        return self._backbone

    def wait(self, timeout: float | None = None) -> Any:
        """Block until loading finished (job workers use this); raises NotReadyError if it failed."""
        self._loaded.wait(timeout)
        return self.get()


class AdapterCache:
    """LRU of loaded adapter runtimes. A load happens outside the cache lock, at most once per adapter."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._items: OrderedDict[str, Any] = OrderedDict()
        self._loading: dict[str, threading.Lock] = {}
        self._lock = threading.Lock()

    def get(self, key: str, load: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
            gate = self._loading.setdefault(key, threading.Lock())
        with gate:
            with self._lock:
                if key in self._items:
                    return self._items[key]
            value = load()
            with self._lock:
                self._items[key] = value
                self._loading.pop(key, None)
                while len(self._items) > self.capacity:
                    self._items.popitem(last=False)
        return value

    def evict(self, key: str) -> None:
        with self._lock:
            self._items.pop(key, None)

    def __len__(self) -> int:
        return len(self._items)


@dataclass
class Session:
    id: str
    owner: str
    adapter_id: str
    embodiment_id: str
    spec: EmbodimentSpec
    task: str
    policy: Any
    """`metacontroller.model.policy.Policy`: stateful (its history window), so one caller at a time."""
    batcher: Any = None
    """The adapter's `StepBatcher`, or None: the session steps on its caller's thread."""
    step: int = 0
    last_used: float = field(default_factory=time.monotonic)
    lock: threading.Lock = field(default_factory=threading.Lock)


class SessionTable:
    """Open sessions, bounded in number; idle ones are dropped when room is needed or on `expire`."""

    def __init__(self, capacity: int, idle_seconds: float) -> None:
        self.capacity = capacity
        self.idle_seconds = idle_seconds
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    def add(self, session: Session) -> None:
        self.expire()
        with self._lock:
            if len(self._sessions) >= self.capacity:
                raise ResourceExhaustedError(f"{self.capacity} sessions are open; close one or retry later")
            self._sessions[session.id] = session

    def get(self, owner: str, id: str) -> Session:
        with self._lock:
            session = self._sessions.get(id)
        if session is None or session.owner != owner:
            raise NotFoundError(f"no session {id!r}")
        session.last_used = time.monotonic()
        return session

    def remove(self, owner: str, id: str) -> None:
        self.get(owner, id)
        with self._lock:
            self._sessions.pop(id, None)

    def remove_adapter(self, adapter_id: str) -> None:
        with self._lock:
            for id in [s.id for s in self._sessions.values() if s.adapter_id == adapter_id]:
                del self._sessions[id]

    def expire(self) -> None:
        cutoff = time.monotonic() - self.idle_seconds
        with self._lock:
            for id in [s.id for s in self._sessions.values() if s.last_used < cutoff]:
                del self._sessions[id]

    def __len__(self) -> int:
        return len(self._sessions)
