"""The whole product in one command: start a server, register a held-out robot from its MJCF, upload its 5
demonstrations, fine-tune an adapter, drive the task's dm_control environment from the evaluation initial
states over gRPC, and print the normalized score and the per-step latency.

Everything goes through the public SDK against a real server (a child process on free loopback ports with
a temporary data directory), exactly as a user's own program would."""

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Args:
    task: str = "hopper-hop_backwards"
    """Suite task (held-out ones: `metacontroller suite list`); its demos come from datasets/<task>/. The
    default is the held-out task on which 200 fine-tuning steps already control the robot (README)."""
    steps: int = 200
    """Fine-tuning steps (a few minutes on 2 CPU cores)."""
    episodes: int = 3
    """Episodes to drive, one per evaluation initial state (datasets/splits.json)."""
    max_steps: int | None = None
    """Cap each episode at this many control steps (smoke tests; the score is then not comparable)."""
    backbone: str | None = None
    """`shipped`, `random` or a backbone directory (default: shipped if committed, else random)."""


def drive_episode(
    session: Any, env: Any, seed: int, max_steps: int | None
) -> tuple[float, list[float], list[float]]:
    """One episode of `env` (a TaskEnv, action repeat 2) from `seed` under `session` (the SDK's): its
    return, and each step's client round trip and server compute time in ms."""
    import time

    import numpy as np

    low, high = env.action_bounds()
    obs = env.reset(seed=seed)
    total, round_trips, server_ms = 0.0, [], []
    while not env.done and (max_steps is None or env.steps < max_steps):
        sent = time.perf_counter()
        extras = obs.extras if obs.extras.size else None
        action = session.act(obs.qpos, obs.qvel, extras, reset=env.steps == 0)
        round_trips.append((time.perf_counter() - sent) * 1e3)
        server_ms.append(session.last_server_time_ms)
        obs, reward = env.step(np.clip(action, low, high))
        total += reward
    return total, round_trips, server_ms


def _say(message: str) -> None:
    print(f"  {message}", flush=True)


def run(args: Args) -> int:
    import sys
    import tempfile
    from pathlib import Path

    import numpy as np

    from metacontroller.client import Client
    from metacontroller.model.data.splits import load_splits
    from metacontroller.model.eval.random_baseline import load_random_returns
    from metacontroller.model.eval.scores import expert_return, normalize
    from metacontroller.model.suite import TASKS, TaskEnv
    from metacontroller.service.bench import percentiles
    from metacontroller.service.local import LocalServer, register_and_finetune
    from metacontroller.service.settings import default_backbone

    if args.task not in TASKS:
        print(f"unknown task {args.task!r}; see `metacontroller suite list`", file=sys.stderr)
        return 2
    held_out = TASKS[args.task].split == "test"
    backbone = args.backbone or default_backbone()
    print(f"Meta-Controller quickstart: {args.task} ({'held out' if held_out else 'a meta-training task'}), "
          f"backbone {backbone}")  # fmt: skip
    if backbone == "random":
        print("  notice: no meta-trained backbone is committed yet (model/weights/shipped/), so this runs an "
              "untrained random backbone: the pipeline is real, the score will be near 0.")  # fmt: skip
    seeds = load_splits().eval_seeds[: args.episodes]
    server_ms: list[float] = []
    round_trips: list[float] = []
    returns: list[float] = []
    with tempfile.TemporaryDirectory(prefix="metacontroller-quickstart-") as tmp:
        print("starting the server (REST + gRPC on loopback, temporary data directory) ...", flush=True)
        server = LocalServer(Path(tmp), backbone)
        with server, Client(server.http_url, grpc=server.grpc_target) as c:
            print(f"  REST {server.http_url}  gRPC {server.grpc_target}")

            prepared = register_and_finetune(c, args.task, args.steps, on_stage=_say)
            adapter_id = prepared.job.adapter_id
            print(f"  adapter {adapter_id} ready; driving {len(seeds)} episode(s) over gRPC", flush=True)
            env = TaskEnv(args.task)
            with c.session(adapter_id, transport="grpc") as session:
                for seed in seeds:
                    total, times, server = drive_episode(session, env, seed, args.max_steps)
                    returns.append(total)
                    round_trips += times
                    server_ms += server
                    print(f"  episode from evaluation state {seed}: {len(times)} steps, return {total:.1f}",
                          flush=True)  # fmt: skip
    expert, random = expert_return(args.task), load_random_returns()[args.task]
    scores = [normalize(r, args.task, expert, random) for r in returns]
    print(f"\nresult on {args.task}: mean return {np.mean(returns):.1f} -> normalized score "
          f"{np.mean(scores):.1f} (100 = the expert demos' mean return {expert:.1f}, "
          f"0 = a random policy's {random:.1f})")  # fmt: skip
    if args.max_steps is not None:
        print(f"  (episodes capped at {args.max_steps} steps: not comparable with full 500-step scores)")
    rtt, model = percentiles(round_trips), percentiles(server_ms)
    print(f"per-step latency over gRPC ({len(round_trips)} steps): client round trip "
          f"p50 {rtt['p50']:.2f} ms, p99 {rtt['p99']:.2f} ms; server model time "
          f"p50 {model['p50']:.2f} ms, p99 {model['p99']:.2f} ms")  # fmt: skip
    return 0
