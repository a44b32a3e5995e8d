"""Generate expert demonstrations into `datasets/<task>/`, one file per trajectory (resumable)."""

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

LIGHT = ("acrobot", "ball_in_cup", "cartpole", "cartpole_two", "pendulum", "point_mass", "reacher",
         "reacher_three", "reacher_four")
"""Embodiments whose episodes take seconds, generated before the walkers, hoppers, cheetahs and wolves."""
WEAK = ("hopper-hop", "hopper-hop_backwards", "walker-run")
"""Tasks where the planner is still far from expert (measured); generated last within their tier."""


@dataclass(frozen=True)
class Args:
    task: str | None = None
    """Task to generate (see `metacontroller suite list`)."""
    all: bool = False
    """Every task: cheap held-out demos, cheap training tasks, heavy held-out, then heavy training (the
    walker's before the cheetah's)."""
    expert: Literal["mppi", "cem", "sac"] | None = None
    """Expert kind: MPPI or CEM sampling-based MPC on the true simulator, or the task's committed SAC policy
    (`model/experts/policies/`) (default: the task's best)."""
    episodes: int | None = None
    """Trajectories per task (default: `default_episodes`: 15 for held-out tasks, 30 for training tasks, 45
    for those demonstrated by a SAC policy, 150 for two reacher tasks)."""
    workers: int = 2
    """Worker processes (each rolls out on one thread)."""
    steps: int = 500
    """Control steps per episode (fewer only for smoke tests)."""
    root: Path | None = None
    """Datasets folder (default: `$METACONTROLLER_DATASETS` or the repository's `datasets/`)."""
    exclude: tuple[str, ...] = ()
    """With --all: skip these tasks or whole embodiments (e.g. `hopper` while its expert is too weak)."""


def _order(tasks: list[str]) -> list[str]:
    from metacontroller.model.suite import TASKS

    def tier(name: str) -> int:
        info = TASKS[name]
        return (0 if info.embodiment in LIGHT else 2) + (0 if info.split == "test" else 1)

    # Within a tier, robots that also have held-out tasks (walker) first: few-shot transfer to their
    # held-out task leans on their training tasks.
    held_out = {info.embodiment for info in TASKS.values() if info.split == "test"}
    return sorted(tasks, key=lambda name: (tier(name), TASKS[name].embodiment not in held_out,
                                           name in WEAK, name))


def _generate(job: tuple[str, int, str, int, Path]) -> tuple[str, int, float, float]:
    from metacontroller.model.data.format import save
    from metacontroller.model.data.store import trajectory_path
    from metacontroller.model.experts.episode import expert_episode

    task, index, kind, steps, root = job
    trajectory = expert_episode(task, index, kind, steps=steps)
    save(trajectory, trajectory_path(root, task, index))
    return task, index, trajectory.meta.episode_return, trajectory.meta.cpu_seconds


def run(args: Args) -> int:
    import logging
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from metacontroller.model.data.store import datasets_root, trajectory_path
    from metacontroller.model.experts.configs import default_episodes, default_kind
    from metacontroller.model.suite import TASKS

    logging.getLogger("absl").setLevel(logging.ERROR)  # dm_control's cheetah settotalmass warning
    if args.all == (args.task is not None):
        print("datagen: give exactly one of --task NAME or --all", file=sys.stderr)
        return 2
    if args.task is not None and args.task not in TASKS:
        print(f"datagen: unknown task {args.task!r}; see `metacontroller suite list`", file=sys.stderr)
        return 2
    root = args.root or datasets_root()
    tasks = _order(list(TASKS)) if args.all or args.task is None else [args.task]
    tasks = [t for t in tasks if t not in args.exclude and TASKS[t].embodiment not in args.exclude]
    jobs: list[tuple[str, int, str, int, Path]] = []
    for task in tasks:
        kind = args.expert or default_kind(task)
        count = args.episodes or default_episodes(task, kind)
        jobs += [(task, i, kind, args.steps, root) for i in range(count)
                 if not trajectory_path(root, task, i).exists()]
    print(f"datagen: {len(jobs)} trajectories to generate into {root} ({args.workers} workers)", flush=True)
    if not jobs:
        return 0
    with ProcessPoolExecutor(args.workers) as pool, tqdm(total=len(jobs), file=sys.stdout) as bar:
        # Submitting in order keeps the priority: the pool takes jobs first-in, first-out.
        futures = [pool.submit(_generate, job) for job in jobs]
        for future in as_completed(futures):
            task, index, episode_return, cpu = future.result()
            bar.write(f"{task} #{index}: return {episode_return:.1f}, {cpu:.0f} cpu-s")
            bar.update()
    return 0
