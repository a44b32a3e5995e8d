"""Summarize the datasets: per task its split, trajectories, steps, expert, returns and CPU time spent.

`metacontroller data summary --write` also writes the committed score table: `datasets/scores.json` and
`datasets/SCORES.md` (the table the README shows), with each task's published reference and a flag where
the expert is below its quality bar (`model/experts/references.py`).
"""

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclass(frozen=True)
class Args:
    action: Annotated[Literal["summary"], tyro.conf.Positional] = "summary"
    """What to do: `summary` of every task's dataset."""
    json: bool = False
    """Print JSON instead of a table."""
    root: Path | None = None
    """Datasets folder (default: `$METACONTROLLER_DATASETS` or the repository's `datasets/`)."""
    write: bool = False
    """Also write ROOT/scores.json and ROOT/SCORES.md (the committed score table)."""


def _mean_stderr(values: list[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, None
    var = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
    return mean, math.sqrt(var / len(values))


def summarize(root: Path | None = None) -> list[dict]:
    """One row per task; the expert return is over the top-stage trajectories (the demonstrating agent)."""
    from metacontroller.model.data.store import TaskDataset
    from metacontroller.model.eval.random_baseline import RANDOM_RETURNS_FILE, load_random_returns
    from metacontroller.model.experts.policies import read_policy_meta
    from metacontroller.model.experts.references import REFERENCE_RETURNS, quality_bar
    from metacontroller.model.suite import TASKS

    random = load_random_returns() if RANDOM_RETURNS_FILE.exists() else {}
    rows = []
    for name, info in TASKS.items():
        metas = TaskDataset(name, root).metas()
        top = max((m.stage for m in metas), default=0)
        mean, stderr = _mean_stderr([m.episode_return for m in metas if m.stage == top])
        policy = read_policy_meta(name) if any(m.expert == "sac" for m in metas) else None
        rows.append({
            "task": name,
            "split": info.split,
            "trajectories": len(metas),
            "steps": sum(m.steps for m in metas),
            "experts": sorted({m.expert for m in metas}),
            "stages": {s: sum(m.stage == s for m in metas) for s in sorted({m.stage for m in metas})},
            "expert_return_mean": mean,
            "expert_return_stderr": stderr,
            "random_return": random.get(name),
            "cpu_seconds": sum(m.cpu_seconds for m in metas),
            "expert_training_cpu_seconds": (policy or {}).get("training_cpu_seconds", 0.0),
            "reference_return": REFERENCE_RETURNS.get(name),
            "weak": mean is not None and (bar := quality_bar(name)) is not None and mean < bar,
        })
    return rows


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def markdown(rows: list[dict]) -> str:
    """The score table: expert return (mean ± s.e. of the top stage) against random and the reference."""
    lines = ["| task | split | trajectories | expert | expert return | random | reference | CPU h (+ expert "
             "training) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        expert = f"{_fmt(r['expert_return_mean'])} ± {_fmt(r['expert_return_stderr'])}"
        if r["weak"]:
            expert = f"**{expert}** (weak)"
        experts = ", ".join(r["experts"]) or "-"
        cpu = f"{r['cpu_seconds'] / 3600:.2f}"
        if r["expert_training_cpu_seconds"]:
            cpu += f" (+ {r['expert_training_cpu_seconds'] / 3600:.2f})"
        lines.append(f"| {r['task']} | {r['split']} | {r['trajectories']} | {experts} | "
                     f"{expert if r['trajectories'] else '-'} | {_fmt(r['random_return'])} | "
                     f"{_fmt(r['reference_return'], '.0f')} | {cpu} |")
    return "\n".join(lines) + "\n"


def write_scores(rows: list[dict], root: Path) -> None:
    from metacontroller.model.atomic import write_atomically

    header = ("Expert demonstrations per task (`metacontroller data summary --write`). Expert return: "
              "mean ± standard error over the top-stage trajectories, out of ~1,000; reference: published "
              "state-based results (none for this project's custom tasks); weak: below its quality bar "
              "(60% of the reference; hopper-hop: 200); CPU h: generating the demonstrations, plus in "
              "brackets training the expert where it is a learned policy (SAC).\n\n")
    text = json.dumps(rows, indent=1) + "\n"
    write_atomically(root / "scores.json", lambda tmp: Path(tmp).write_text(text))
    write_atomically(root / "SCORES.md", lambda tmp: Path(tmp).write_text(header + markdown(rows)))


def run(args: Args) -> int:
    from metacontroller.model.data.store import datasets_root

    rows = summarize(args.root)
    if args.write:
        write_scores(rows, args.root or datasets_root())
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0

    print(f"{'task':28s} {'split':5s} {'traj':>5s} {'expert':>14s} {'random':>7s} {'cpu-h':>6s}  stages")
    for r in rows:
        expert = f"{_fmt(r['expert_return_mean'])}±{_fmt(r['expert_return_stderr'])}"
        print(f"{r['task']:28s} {r['split']:5s} {r['trajectories']:5d} {expert:>14s} "
              f"{_fmt(r['random_return']):>7s} {r['cpu_seconds'] / 3600:6.2f}  {r['stages']}")
    return 0
