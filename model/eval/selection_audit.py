"""What choosing a snapshot on the 10 selection states costs: one few-shot run of the table (its settings
and seed), with every snapshot also rolled out on more selection-like states and on the 20 evaluation
states. The run still keeps the snapshot that the protocol's states choose; the other scores are recorded,
never used, so the audit says how far that choice falls from the run's best snapshot on the evaluation
states and whether more selection states would choose better.

Writes OUTPUT/<method>-<task>-<seed>.jsonl (one row per snapshot) and OUTPUT/audit.md, the summary of every
run in OUTPUT.
"""

import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from metacontroller.model.atomic import write_atomically
from metacontroller.model.data.splits import SELECTION_SEED_BASE, load_splits
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.eval.fewshot import Selection, score
from metacontroller.model.eval.rollout import Rollouts
from metacontroller.model.eval.table import HELD_OUT, Sources, TableConfig, train_run
from metacontroller.model.suite import TASKS

AUDITED = ("ours", "fsdt", "metamorph")


@dataclass(frozen=True)
class AuditConfig:
    method: str = "ours"
    """ours, fsdt or metamorph."""
    task: str = "hopper-hop"
    """A suite task with demonstrations (the held-out tasks are the ones the table reports)."""
    seed: int = 0
    """Training seed."""
    steps: int = 2400
    """Optimizer steps of the few-shot training."""
    select_every: int = 300
    """Snapshots scored every this many steps."""
    more_states: int = 30
    """Selection-like initial states after the protocol's 10 (seeds 200,010 on, disjoint from the others)."""
    backbone: str = "shipped"
    """Ours: `shipped`, `random` or a backbone directory."""
    output: Path = Path("results/selection-audit")
    """Folder of the per-run rows and the summary."""
    threads: int = 1
    """torch threads (0: torch's default)."""

    def __post_init__(self) -> None:
        if self.method not in AUDITED:
            raise InvalidInputError(f"method {self.method!r} is not one of {', '.join(AUDITED)}")
        if self.task not in TASKS:
            raise InvalidInputError(f"unknown task {self.task!r} (`metacontroller suite` lists them)")
        if self.more_states < 0 or self.select_every <= 0 or self.steps <= 0:
            raise InvalidInputError("steps and select_every must be positive and more_states at least 0")


def audit_seeds(more: int) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
    """The protocol's selection states, `more` selection-like ones after them, the evaluation states."""
    splits = load_splits()
    first = SELECTION_SEED_BASE + len(splits.selection_seeds)
    extra = tuple(range(first, first + more))
    if set(extra) & (set(splits.selection_seeds) | set(splits.eval_seeds)):
        raise InvalidInputError(f"the audit's states {first}... overlap the committed splits")
    return splits.selection_seeds, extra, splits.eval_seeds


def run_audit(config: AuditConfig) -> Path:
    """Train one run, recording every snapshot's scores; returns the rows' file."""
    import torch

    if config.threads:
        torch.set_num_threads(config.threads)
    selection, extra, evaluation = audit_seeds(config.more_states)
    n, m = len(selection), len(extra)
    rows: list[dict[str, Any]] = []

    def record(returns: Rollouts) -> float:
        r = returns.returns
        protocol = float(np.mean(r[:n]))
        evaluated = score(config.task, Rollouts(r[n + m :], evaluation))
        rows.append({"selection": protocol, "selection_more": float(np.mean(r[: n + m])),
                     "evaluation_return": evaluated.returns.mean,
                     "evaluation_normalized": evaluated.normalized_mean})  # fmt: skip
        return protocol

    table = TableConfig(methods=config.method, backbone=config.backbone, steps=config.steps,
                        select_every=config.select_every, seed=config.seed)  # fmt: skip
    config.output.mkdir(parents=True, exist_ok=True)
    _, metrics = train_run(config.method, config.task, table, Sources(table), config.output,
                           selection=Selection(selection + extra + evaluation, record))  # fmt: skip
    rows = [{"snapshot": step, **row} for (step, _), row in zip(metrics["curve"], rows, strict=True)]
    path = config.output / f"{config.method}-{config.task}-{config.seed}.jsonl"
    text = "".join(json.dumps(row) + "\n" for row in rows)
    write_atomically(path, lambda tmp: Path(tmp).write_text(text))
    (config.output / f"{config.task}-{config.seed}.safetensors").unlink(missing_ok=True)  # ours' adapter
    summary = summarize(config.output)
    write_atomically(config.output / "audit.md", lambda tmp: Path(tmp).write_text(summary))
    return path


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    ranks = [np.argsort(np.argsort(x)) for x in (a, b)]
    return float(np.corrcoef(ranks[0], ranks[1])[0, 1])


def summarize(folder: Path) -> str:
    """Per (method, task), over its runs: the evaluation score of the snapshot each choice keeps."""
    picks: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(folder.glob("*.jsonl")):
        method, run = path.stem.split("-", 1)  # <method>-<task>-<seed>; tasks hold hyphens, methods not
        task = run.rsplit("-", 1)[0]
        rows = [json.loads(line) for line in path.read_text().splitlines()]
        evaluation = np.array([r["evaluation_normalized"] for r in rows])
        protocol, more = (np.array([r[k] for r in rows]) for k in ("selection", "selection_more"))
        cell = picks[(method, task)]
        cell["protocol"].append(evaluation[protocol.argmax()])
        cell["more"].append(evaluation[more.argmax()])
        cell["oracle"].append(evaluation.max())
        cell["mean"].append(evaluation.mean())
        cell["last"].append(evaluation[-1])
        cell["rho_protocol"].append(_rank_correlation(protocol, evaluation))
        cell["rho_more"].append(_rank_correlation(more, evaluation))
    order = {task: i for i, task in enumerate(HELD_OUT)}
    lines = ["| method | task | runs | kept by the 10 states | by all selection states | best snapshot | "
             "mean snapshot | last snapshot | rank corr. 10 | rank corr. all |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for (method, task), cell in sorted(picks.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99))):
        values = [f"{np.mean(cell[k]):.1f}" for k in ("protocol", "more", "oracle", "mean", "last")]
        values += [f"{np.mean(cell[k]):.2f}" for k in ("rho_protocol", "rho_more")]
        lines.append(f"| {method} | {task} | {len(cell['protocol'])} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"
