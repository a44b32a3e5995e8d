"""What `metacontroller bench` measures against a running server, through the public SDK only.

Per-step latency is the client's round trip (observation sent -> action received) next to the server's
own compute time for that step (`server_time_ms`), so the transport's share is the difference. Concurrent
sessions are paced like real control loops: each step has a slot of 1/rate seconds, a late step is one
whose action arrives after its slot ends, and the loop then catches up without sleeping.
"""

import os
import platform
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Frame = tuple[np.ndarray, np.ndarray, np.ndarray]
"""(qpos, qvel, extras) of one observation."""

HOLD_LATE_FRACTION = 0.01
"""A paced session holds its rate when at most this fraction of its steps are late."""


def percentiles(values: Sequence[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "mean": float("nan"), "max": float("nan")}
    return {"p50": float(np.percentile(array, 50)), "p99": float(np.percentile(array, 99)),
            "mean": float(array.mean()), "max": float(array.max())}  # fmt: skip


@dataclass
class StreamRun:
    """One session's measured steps (warm-up steps excluded)."""

    round_trip_ms: list[float] = field(default_factory=list)
    server_ms: list[float] = field(default_factory=list)
    seconds: float = 0.0
    late: int = 0
    rate_hz: float | None = None
    """The pace asked for; None: back to back."""

    @property
    def steps(self) -> int:
        return len(self.round_trip_ms)

    @property
    def transport_ms(self) -> list[float]:
        """Per step, round trip minus the server's compute: serialization, network, thread hand-offs."""
        return [rtt - server for rtt, server in zip(self.round_trip_ms, self.server_ms, strict=True)]

    @property
    def achieved_hz(self) -> float:
        return self.steps / self.seconds if self.seconds else 0.0

    @property
    def holds_rate(self) -> bool:
        return self.rate_hz is not None and self.late <= HOLD_LATE_FRACTION * self.steps

    def summary(self) -> dict[str, Any]:
        out = {"steps": self.steps, "round_trip_ms": percentiles(self.round_trip_ms),
               "server_ms": percentiles(self.server_ms), "transport_ms": percentiles(self.transport_ms),
               "achieved_hz": self.achieved_hz}  # fmt: skip
        if self.rate_hz is not None:
            out.update(rate_hz=self.rate_hz, late_steps=self.late, holds_rate=self.holds_rate)
        return out


def run_session(
    session: Any,
    frames: Sequence[Frame],
    steps: int,
    warmup: int = 20,
    rate_hz: float | None = None,
    start: threading.Barrier | None = None,
) -> StreamRun:
    """Stream `warmup + steps` observations through `session` (a `metacontroller.client.Session`), cycling
    through `frames` and resetting the history at each cycle's start; `start` lines up concurrent runs."""

    def step(i: int) -> float:
        qpos, qvel, extras = frames[i % len(frames)]
        sent = time.perf_counter()
        session.act(qpos, qvel, extras if extras.size else None, reset=i % len(frames) == 0)
        return time.perf_counter() - sent

    for i in range(warmup):  # opens the stream and fills caches; not measured
        step(i)
    if start is not None:
        start.wait()
    run = StreamRun(rate_hz=rate_hz)
    period = 1.0 / rate_hz if rate_hz else 0.0
    began = time.perf_counter()
    for i in range(steps):
        slot = began + i * period
        if period and (wait := slot - time.perf_counter()) > 0:
            time.sleep(wait)
        run.round_trip_ms.append(step(warmup + i) * 1e3)
        run.server_ms.append(session.last_server_time_ms)
        if period and time.perf_counter() > slot + period:
            run.late += 1
    # Paced: measured against the slots, so an on-time run is exactly `rate_hz`.
    run.seconds = max(time.perf_counter() - began, steps * period)
    return run


def concurrent_sessions(make_client: Any, adapter_id: str, frames: Sequence[Frame], sessions: int,
                        steps: int, rate_hz: float, warmup: int = 20) -> list[StreamRun]:  # fmt: skip
    """`sessions` robots at once, each its own client, thread and gRPC stream, paced at `rate_hz`."""
    runs: list[StreamRun | None] = [None] * sessions
    errors: list[BaseException] = []
    start = threading.Barrier(sessions)

    def robot(index: int) -> None:
        try:
            with make_client() as client, client.session(adapter_id, transport="grpc") as session:
                runs[index] = run_session(session, frames, steps, warmup, rate_hz, start)
        except BaseException as e:  # reported below; a dead robot must not hang the others at the barrier
            errors.append(e)
            start.abort()

    threads = [threading.Thread(target=robot, args=(i,), name=f"robot-{i}") for i in range(sessions)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    return [run for run in runs if run is not None]


def pooled(runs: Sequence[StreamRun]) -> dict[str, Any]:
    """All sessions' steps together, and how many sessions held their rate."""
    return {
        "sessions": len(runs),
        "rate_hz": runs[0].rate_hz if runs else None,
        "steps": sum(r.steps for r in runs),
        "round_trip_ms": percentiles([x for r in runs for x in r.round_trip_ms]),
        "server_ms": percentiles([x for r in runs for x in r.server_ms]),
        "transport_ms": percentiles([x for r in runs for x in r.transport_ms]),
        "achieved_hz": [r.achieved_hz for r in runs],
        "late_steps": [r.late for r in runs],
        "sessions_holding_rate": sum(r.holds_rate for r in runs),
    }


def machine() -> dict[str, Any]:
    """Where the numbers came from: CPUs and the load (other processes) when the run started."""
    return {"cpus": os.cpu_count(), "load_average_1m": os.getloadavg()[0], "platform": platform.platform(),
            "python": platform.python_version()}  # fmt: skip


def table(results: dict[str, Any]) -> str:
    """The human-readable report of `metacontroller bench`."""
    rows = []

    def row(name: str, summary: dict[str, Any], note: str = "") -> None:
        rtt, server, transport = summary["round_trip_ms"], summary["server_ms"], summary["transport_ms"]
        cells = [name, summary["steps"], f"{rtt['p50']:.2f}", f"{rtt['p99']:.2f}", f"{server['p50']:.2f}",
                 f"{server['p99']:.2f}", f"{transport['p50']:.2f}", note]  # fmt: skip
        rows.append("| " + " | ".join(str(c) for c in cells) + " |")

    single = results["grpc_1"]
    row("gRPC, 1 session, back to back", single, f"{single['achieved_hz']:.0f} steps/s")
    many = results["grpc_concurrent"]
    rates = many["achieved_hz"]
    note = (f"{many['sessions_holding_rate']}/{many['sessions']} hold {many['rate_hz']:g} Hz (per session "
            f"{min(rates):.1f}-{max(rates):.1f} Hz, {sum(many['late_steps'])} late steps)")  # fmt: skip
    row(f"gRPC, {many['sessions']} sessions at {many['rate_hz']:g} Hz", many, note)
    rest = results["rest_1"]
    row("REST act, 1 session, back to back", rest, f"{rest['achieved_hz']:.0f} steps/s")
    job = results["finetune"]
    m = results["machine"]
    return "\n".join([
        "| measurement | steps | round trip p50 ms | p99 ms | server model p50 ms | p99 ms "
        "| transport p50 ms | |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"fine-tuning job, {job['steps']} steps: {job['wall_seconds']:.1f} s wall (submit -> succeeded), "
        f"{job['train_seconds']:.1f} s training",
        f"backbone {results['backbone']} ({results['backbone_hash']}); task {results['task']}; "
        f"{m['cpus']} CPUs, 1-min load average {m['load_average_1m']:.2f} at start",
    ])  # fmt: skip
