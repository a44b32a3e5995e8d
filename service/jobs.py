"""Job runners: the interface, and the embedded default (worker threads in the server process).

A runner owns scheduling only; what a job does is the `execute` callable it is given (service/training.py).
A distributed runner (e.g. Ray tasks) implements the same protocol over the same JobStore.
"""

import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from metacontroller.model.errors import MetaControllerError
from metacontroller.service.stores.base import JobStore
from metacontroller.service.stores.records import JobRecord

log = logging.getLogger(__name__)

PROGRESS_EVENTS = 100
"""Progress events recorded per job at most (plus the last step): bounds the event log's size."""
PROGRESS_SECONDS = 2.0
"""...and at least one every this many seconds, so a long job visibly moves."""
CANCEL_POLL_SECONDS = 0.2
"""How often a running job re-reads its cancel flag from the store."""


class JobInterrupted(Exception):
    """Raised through `execute` when the server stops: the job is queued again, not cancelled."""


class JobCancelled(Exception):
    """Raised through `execute` when the job's owner cancelled it."""


class JobRunner(Protocol):
    def start(self) -> None:
        """Recover jobs a previous process left running, then begin executing queued jobs."""
        ...

    def notify(self) -> None:
        """A job was queued."""
        ...

    def stop(self, timeout: float = 10.0) -> None:
        """Interrupt running jobs (they go back to the queue) and stop."""
        ...


class JobContext:
    """What a running job may do: report events and ask whether it should stop."""

    def __init__(self, store: JobStore, job: JobRecord, stopping: threading.Event) -> None:
        self.store = store
        self.job = job
        self._stopping = stopping
        self._last_poll = 0.0
        self._last_event = time.monotonic()
        self._cancelled = False

    def emit(self, event: dict[str, Any]) -> None:
        step, total = int(event.get("step", 0)), max(int(event.get("total", 1)), 1)
        every = max(total // PROGRESS_EVENTS, 1)
        now = time.monotonic()
        if step % every == 0 or step >= total or now - self._last_event > PROGRESS_SECONDS:
            self._last_event = now
            data = {k: v for k, v in event.items() if isinstance(v, int | float | str | bool)}
            self.store.add_event(self.job.id, "progress", data)
            self.store.update_job(self.job.id, progress=min(step / total, 1.0))

    def stop_error(self) -> Exception:
        """Why `should_stop()` said stop, as the exception `execute` raises to end the job."""
        return JobInterrupted() if self._stopping.is_set() else JobCancelled()

    def should_stop(self) -> bool:
        if self._stopping.is_set():
            return True
        now = time.monotonic()
        if not self._cancelled and now - self._last_poll > CANCEL_POLL_SECONDS:
            self._last_poll = now
            current = self.store.get_job(None, self.job.id)
            self._cancelled = current is None or current.cancel_requested
        return self._cancelled


class ThreadJobRunner:
    """`workers` threads, each running one job at a time, oldest queued first."""

    def __init__(
        self,
        store: JobStore,
        execute: Callable[[JobRecord, JobContext], None],
        workers: int = 1,
        max_attempts: int = 2,
    ) -> None:
        self.store = store
        self.execute = execute
        self.workers = workers
        self.max_attempts = max_attempts
        self._wake = threading.Condition()
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        self.recover()
        for i in range(self.workers):
            thread = threading.Thread(target=self._work, name=f"job-worker-{i}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def recover(self) -> None:
        """Jobs still `running` belong to a process that died: run them again, or fail them with a reason."""
        for job in self.store.jobs_with_status("running"):
            if job.cancel_requested:
                self._finish(job, "cancelled", None, "cancelled while the server was down")
            elif job.attempts >= self.max_attempts:
                reason = f"the server stopped while the job was running ({job.attempts} attempts)"
                self._finish(job, "failed", reason, reason)
            else:
                self.store.update_job(job.id, status="queued", progress=0.0)
                self.store.add_event(
                    job.id, "status", {"status": "queued", "message": "requeued after restart"}
                )

    def notify(self) -> None:
        with self._wake:
            self._wake.notify_all()

    def stop(self, timeout: float = 10.0) -> None:
        self._stopping.set()
        self.notify()
        deadline = time.monotonic() + timeout
        for thread in self._threads:
            thread.join(max(deadline - time.monotonic(), 0.0))

    def _work(self) -> None:
        while not self._stopping.is_set():
            job = self.store.claim_next()
            if job is None:
                with self._wake:
                    self._wake.wait(timeout=1.0)
                continue
            self._run(job)

    def _run(self, job: JobRecord) -> None:
        self.store.add_event(job.id, "status", {"status": "running", "attempt": job.attempts})
        context = JobContext(self.store, job, self._stopping)
        try:
            self.execute(job, context)
        except JobInterrupted:
            self.store.update_job(job.id, status="queued", progress=0.0)
            self.store.add_event(job.id, "status", {"status": "queued", "message": "server stopping"})
        except JobCancelled:
            self._finish(job, "cancelled", None, "cancelled by its owner")
        except MetaControllerError as e:
            self._finish(job, "failed", e.message, e.message)
        except Exception as e:  # a job must never take its worker thread down with it
            log.exception("job %s failed", job.id)
            reason = f"internal error: {type(e).__name__}: {e}"
            self._finish(job, "failed", reason, reason)
        else:
            self.store.add_event(job.id, "status", {"status": "succeeded"})

    def _finish(self, job: JobRecord, status: str, error: str | None, message: str) -> None:
        self.store.update_job(job.id, status=status, error=error, finished_at=time.time())
        self.store.add_event(job.id, "status", {"status": status, "message": message})
