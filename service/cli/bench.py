"""Benchmark a real server on loopback: per-step action latency over gRPC (1 session back to back, then
N concurrent sessions paced at a control rate), REST act latency, and fine-tuning job wall time.

The server runs in a child process with a temporary data directory; it serves the task's robot, registered
from its XML and fine-tuned on the committed 5-shot demonstrations."""

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Args:
    task: str = "reacher_four-easy"
    """Suite task whose robot and 5-shot demonstrations are served."""
    backbone: str | None = None
    """`shipped`, `random` or a backbone directory (default: shipped if committed, else random)."""
    steps: int = 2000
    """Measured steps of the single gRPC session."""
    sessions: int = 16
    """Concurrent gRPC sessions."""
    session_steps: int = 500
    """Measured steps per concurrent session (500 steps at 50 Hz: 10 s)."""
    rate: float = 50.0
    """Control rate of each concurrent session, Hz."""
    rest_steps: int = 500
    """Measured REST act steps."""
    warmup: int = 20
    """Unmeasured steps before each measurement."""
    finetune_steps: int = 50
    """Steps of the timed fine-tuning job (it also makes the adapter the sessions use)."""
    output: Path | None = None
    """Also write the results as JSON here (e.g. results/bench.json)."""


def measure(args: Args, http_url: str, grpc_target: str) -> dict[str, Any]:
    from metacontroller.client import Client
    from metacontroller.service import bench
    from metacontroller.service.local import few_shot_demos, register_and_finetune

    _, demos = few_shot_demos(args.task)
    frames = list(zip(demos[0]["qpos"], demos[0]["qvel"], demos[0]["extras"], strict=True))

    def client() -> Client:
        return Client(http_url, grpc=grpc_target)

    with client() as c:
        prepared = register_and_finetune(c, args.task, args.finetune_steps)
        adapter = c.adapter(prepared.job.adapter_id)
        print(f"gRPC: 1 session, {args.steps} steps back to back", flush=True)
        with c.session(adapter["id"], transport="grpc") as session:
            single = bench.run_session(session, frames, args.steps, args.warmup)
        print(f"gRPC: {args.sessions} sessions at {args.rate:g} Hz, {args.session_steps} steps each",
              flush=True)  # fmt: skip
        runs = bench.concurrent_sessions(client, adapter["id"], frames, args.sessions, args.session_steps,
                                         args.rate, args.warmup)  # fmt: skip
        print(f"REST: 1 session, {args.rest_steps} steps back to back", flush=True)
        with c.session(adapter["id"], transport="rest") as session:
            rest = bench.run_session(session, frames, args.rest_steps, args.warmup)
    train_seconds = adapter["metadata"].get("metrics", {}).get("seconds", float("nan"))
    return {
        "task": args.task,
        "backbone_hash": adapter["backbone_hash"],
        "grpc_1": single.summary(),
        "grpc_concurrent": {**bench.pooled(runs), "per_session": [r.summary() for r in runs]},
        "rest_1": rest.summary(),
        "finetune": {"steps": args.finetune_steps, "wall_seconds": prepared.job_seconds,
                     "train_seconds": train_seconds},  # fmt: skip
    }


def run(args: Args) -> int:
    import tempfile
    import time

    from metacontroller.service import bench
    from metacontroller.service.local import LocalServer
    from metacontroller.service.settings import default_backbone

    backbone = args.backbone or default_backbone()
    machine = bench.machine()  # before anything of ours runs: the load is the rest of the machine's
    started = time.strftime("%Y-%m-%d %H:%M:%S %z")
    with (
        tempfile.TemporaryDirectory(prefix="metacontroller-bench-") as tmp,
        LocalServer(Path(tmp), backbone) as s,
    ):
        print(f"server: REST {s.http_url}  gRPC {s.grpc_target}  backbone {backbone}", flush=True)
        measured = measure(args, s.http_url, s.grpc_target)
    results = {"date": started, "backbone": backbone, "machine": machine, **measured}
    print(bench.table(results))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {args.output}")
    return 0
