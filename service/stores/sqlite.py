"""The embedded registry and job store: one SQLite file (WAL), safe across threads and restarts.

One connection guarded by a lock: the service's writes are small and rare next to its reads, and
serializing them keeps every multi-row change (job succeeded + adapter visible) a single transaction.
"""

import dataclasses
import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from metacontroller.service.stores.records import (
    AdapterRecord,
    DemonstrationsRecord,
    EmbodimentRecord,
    JobEvent,
    JobRecord,
    JobStatus,
)

SCHEMA = """
CREATE TABLE IF NOT EXISTS embodiments (
    id TEXT PRIMARY KEY, owner TEXT NOT NULL, name TEXT NOT NULL, spec TEXT NOT NULL,
    created_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS demonstrations (
    id TEXT PRIMARY KEY, owner TEXT NOT NULL, embodiment_id TEXT NOT NULL, task TEXT NOT NULL,
    trajectories INTEGER NOT NULL, steps INTEGER NOT NULL, created_at REAL NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY, owner TEXT NOT NULL, embodiment_id TEXT NOT NULL, demonstrations_id TEXT NOT NULL,
    task TEXT NOT NULL, hyperparameters TEXT NOT NULL, status TEXT NOT NULL, created_at REAL NOT NULL,
    progress REAL NOT NULL, adapter_id TEXT, error TEXT, attempts INTEGER NOT NULL,
    cancel_requested INTEGER NOT NULL, started_at REAL, finished_at REAL);
CREATE INDEX IF NOT EXISTS jobs_by_status ON jobs (status, created_at);
CREATE TABLE IF NOT EXISTS job_events (
    job_id TEXT NOT NULL, seq INTEGER NOT NULL, created_at REAL NOT NULL, kind TEXT NOT NULL,
    data TEXT NOT NULL, PRIMARY KEY (job_id, seq));
CREATE TABLE IF NOT EXISTS adapters (
    id TEXT PRIMARY KEY, owner TEXT NOT NULL, embodiment_id TEXT NOT NULL, demonstrations_id TEXT NOT NULL,
    job_id TEXT NOT NULL, task TEXT NOT NULL, backbone_hash TEXT NOT NULL, metadata TEXT NOT NULL,
    size_bytes INTEGER NOT NULL, created_at REAL NOT NULL);
"""

_JSON_COLUMNS = {"spec", "hyperparameters", "metadata", "data"}


def _row(cls: type, row: sqlite3.Row) -> Any:
    values = {k: json.loads(row[k]) if k in _JSON_COLUMNS else row[k] for k in dict(row)}
    if cls is JobRecord:
        values["cancel_requested"] = bool(values["cancel_requested"])
    return cls(**values)


def _values(record: Any) -> dict[str, Any]:
    return {k: json.dumps(v) if k in _JSON_COLUMNS else v for k, v in dataclasses.asdict(record).items()}


class SqliteStore:
    """Implements both `RegistryStore` and `JobStore` over one database file."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None, timeout=30)
        self._db.row_factory = sqlite3.Row
        self._lock = threading.RLock()
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: durable across process crashes
        self._db.executescript(SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def _insert(self, db: sqlite3.Connection, table: str, record: Any) -> None:
        values = _values(record)
        columns = ", ".join(values)
        marks = ", ".join(f":{k}" for k in values)
        db.execute(f"INSERT INTO {table} ({columns}) VALUES ({marks})", values)

    def _one(self, cls: type, sql: str, *args: Any) -> Any:
        with self._lock:
            row = self._db.execute(sql, args).fetchone()
        return None if row is None else _row(cls, row)

    def _all(self, cls: type, sql: str, *args: Any) -> list[Any]:
        with self._lock:
            rows = self._db.execute(sql, args).fetchall()
        return [_row(cls, r) for r in rows]

    # --- registry ---------------------------------------------------------------------------------------
    def add_embodiment(self, record: EmbodimentRecord) -> None:
        with self._transaction() as db:
            self._insert(db, "embodiments", record)

    def get_embodiment(self, owner: str, id: str) -> EmbodimentRecord | None:
        return self._one(EmbodimentRecord, "SELECT * FROM embodiments WHERE id = ? AND owner = ?", id, owner)

    def list_embodiments(self, owner: str) -> list[EmbodimentRecord]:
        return self._all(
            EmbodimentRecord, "SELECT * FROM embodiments WHERE owner = ? ORDER BY created_at", owner
        )

    def add_demonstrations(self, record: DemonstrationsRecord) -> None:
        with self._transaction() as db:
            self._insert(db, "demonstrations", record)

    def get_demonstrations(self, owner: str, id: str) -> DemonstrationsRecord | None:
        sql = "SELECT * FROM demonstrations WHERE id = ? AND owner = ?"
        return self._one(DemonstrationsRecord, sql, id, owner)

    def list_demonstrations(self, owner: str, embodiment_id: str) -> list[DemonstrationsRecord]:
        sql = "SELECT * FROM demonstrations WHERE owner = ? AND embodiment_id = ? ORDER BY created_at"
        return self._all(DemonstrationsRecord, sql, owner, embodiment_id)

    def get_adapter(self, owner: str, id: str) -> AdapterRecord | None:
        return self._one(AdapterRecord, "SELECT * FROM adapters WHERE id = ? AND owner = ?", id, owner)

    def list_adapters(self, owner: str) -> list[AdapterRecord]:
        return self._all(AdapterRecord, "SELECT * FROM adapters WHERE owner = ? ORDER BY created_at", owner)

    def delete_adapter(self, owner: str, id: str) -> bool:
        with self._transaction() as db:
            return db.execute("DELETE FROM adapters WHERE id = ? AND owner = ?", (id, owner)).rowcount > 0

    def adapter_ids(self) -> set[str]:
        with self._lock:
            return {r[0] for r in self._db.execute("SELECT id FROM adapters")}

    # --- jobs -------------------------------------------------------------------------------------------
    def add_job(self, record: JobRecord) -> None:
        with self._transaction() as db:
            self._insert(db, "jobs", record)

    def get_job(self, owner: str | None, id: str) -> JobRecord | None:
        if owner is None:
            return self._one(JobRecord, "SELECT * FROM jobs WHERE id = ?", id)
        return self._one(JobRecord, "SELECT * FROM jobs WHERE id = ? AND owner = ?", id, owner)

    def list_jobs(self, owner: str) -> list[JobRecord]:
        return self._all(JobRecord, "SELECT * FROM jobs WHERE owner = ? ORDER BY created_at", owner)

    def jobs_with_status(self, status: JobStatus) -> list[JobRecord]:
        return self._all(JobRecord, "SELECT * FROM jobs WHERE status = ? ORDER BY created_at", status)

    def count_jobs(self, statuses: tuple[JobStatus, ...]) -> dict[JobStatus, int]:
        with self._lock:
            rows = self._db.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall()
        counts = {status: 0 for status in statuses}
        counts.update({r[0]: r[1] for r in rows if r[0] in counts})
        return counts

    def claim_next(self) -> JobRecord | None:
        with self._transaction() as db:
            row = db.execute(
                "SELECT id FROM jobs WHERE status = 'queued' ORDER BY created_at LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            db.execute(
                "UPDATE jobs SET status = 'running', attempts = attempts + 1, started_at = ?, error = NULL "
                "WHERE id = ?",
                (time.time(), row[0]),
            )
            claimed = db.execute("SELECT * FROM jobs WHERE id = ?", (row[0],)).fetchone()
        return _row(JobRecord, claimed)

    def update_job(self, id: str, **changes: Any) -> JobRecord:
        values = {k: json.dumps(v) if k in _JSON_COLUMNS else v for k, v in changes.items()}
        assignments = ", ".join(f"{k} = :{k}" for k in values)
        with self._transaction() as db:
            db.execute(f"UPDATE jobs SET {assignments} WHERE id = :id", {**values, "id": id})
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (id,)).fetchone()
        return _row(JobRecord, row)

    def request_cancel(self, owner: str, id: str) -> JobRecord | None:
        with self._transaction() as db:
            db.execute(
                "UPDATE jobs SET status = 'cancelled', finished_at = ? WHERE id = ? AND owner = ? "
                "AND status = 'queued'",
                (time.time(), id, owner),
            )
            db.execute(
                "UPDATE jobs SET cancel_requested = 1 WHERE id = ? AND owner = ? AND status = 'running'",
                (id, owner),
            )
            row = db.execute("SELECT * FROM jobs WHERE id = ? AND owner = ?", (id, owner)).fetchone()
        return None if row is None else _row(JobRecord, row)

    def finish_with_adapter(self, id: str, adapter: AdapterRecord) -> None:
        with self._transaction() as db:
            self._insert(db, "adapters", adapter)
            db.execute(
                "UPDATE jobs SET status = 'succeeded', progress = 1.0, adapter_id = ?, finished_at = ? "
                "WHERE id = ?",
                (adapter.id, time.time(), id),
            )

    def add_event(self, job_id: str, kind: str, data: dict[str, Any]) -> JobEvent:
        with self._transaction() as db:
            row = db.execute(
                "SELECT COALESCE(MAX(seq), 0) FROM job_events WHERE job_id = ?", (job_id,)
            ).fetchone()
            event = JobEvent(job_id=job_id, seq=row[0] + 1, created_at=time.time(), kind=kind, data=data)
            self._insert(db, "job_events", event)
        return event

    def events(self, owner: str, job_id: str, after: int = 0) -> list[JobEvent]:
        sql = (
            "SELECT e.* FROM job_events e JOIN jobs j ON j.id = e.job_id "
            "WHERE e.job_id = ? AND j.owner = ? AND e.seq > ? ORDER BY e.seq"
        )
        return self._all(JobEvent, sql, job_id, owner, after)
