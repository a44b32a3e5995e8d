"""The paper's Table 1: k-shot behaviour cloning on the 8 held-out tasks, ours against the baselines.

For each (method, task): train on the task's fixed k-shot demonstrations (ours: `finetune_on_task`; the
baselines: their own training), select snapshots on the selection states, report the return on the
evaluation states and its normalized score. A cell repeats this for `train_seeds` training seeds and
reports their mean. Every finished training run is cached in RESULTS/table1-<k>shot/<method>/<task>.json.gz
together with the settings and weights that produced it, so an interrupted run resumes, more seeds add to
the runs already there, and a run with other settings recomputes. Several state-noise levels make a cell of
each level's cached runs (<method>/state-noise-<level>/<task>.json.gz): each seed keeps the level with the
best selection score, so adding a level trains only that level. The table itself is written as
RESULTS/table1-<k>shot.json and .md, and shows every cell cached in RESULTS with the same settings, not
only the requested ones.
"""

import gzip
import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch

from metacontroller.model.atomic import write_atomically
from metacontroller.model.data.episodes import EpisodeShape, check_state_noise
from metacontroller.model.data.splits import load_splits
from metacontroller.model.data.store import TaskDataset
from metacontroller.model.errors import InvalidInputError
from metacontroller.model.eval.baselines.fsdt import FSDTConfig, train_fsdt
from metacontroller.model.eval.baselines.metamorph import FinetuneMode, finetune_metamorph
from metacontroller.model.eval.fewshot import (
    Selection,
    demo_ids,
    demonstrations,
    finetune_on_task,
    protocol_selection,
    score,
    task_runtime,
)
from metacontroller.model.eval.open_loop import open_loop_error, unseen_trajectories
from metacontroller.model.eval.rollout import LockstepController, rollout
from metacontroller.model.suite import TASKS, embodiment_spec
from metacontroller.model.train.finetune import FinetuneConfig, check_factors
from metacontroller.model.train.loop import FitConfig, check_anchor
from metacontroller.model.train.metamorph import MetaMorphCheckpoint
from metacontroller.model.weights import Backbone, load_backbone

METHODS = {"fsdt": "FS-DT", "metamorph": "MetaMorph", "ours": "Ours"}
"""Method id -> row label, in the paper's row order."""
HELD_OUT = ("hopper-hop", "hopper-hop_backwards", "hopper-stand", "wolf-walk", "wolf-run",
            "reacher_four-easy", "reacher_four-hard", "walker-walk_backwards")  # fmt: skip
"""The paper's column order."""
COLUMNS = ("hopper hop", "hopper hop-bwd.", "hopper stand", "wolf walk", "wolf run", "reacher-four easy",
           "reacher-four hard", "walker walk-bwd.")  # fmt: skip
PAPER: dict[int, dict[str, tuple[tuple[float, float], ...]]] = {
    5: {  # paper Table 1
        "fsdt": ((1.6, 1.5), (56.9, 6.2), (9.8, 0.9), (44.7, 10.8), (35.8, 7.2), (-0.7, 4.2), (5.5, 4.9),
                 (20.6, 8.6)),
        "metamorph": ((33.4, 4.9), (81.8, 2.4), (54.1, 4.7), (73.0, 4.4), (29.7, 4.6), (-4.1, 2.6),
                      (3.8, 3.1), (31.8, 8.6)),
        "ours": ((49.1, 6.1), (87.2, 1.6), (82.5, 4.9), (91.7, 5.1), (67.3, 3.1), (56.1, 8.8), (50.8, 10.6),
                 (84.3, 5.7)),
    },  # fmt: skip
    3: {  # paper's 3-shot table (no FS-DT row)
        "metamorph": ((13.4, 2.8), (76.8, 2.5), (33.9, 4.3), (51.8, 8.4), (26.4, 2.5), (2.5, 3.7), (4.0, 4.2),
                      (18.8, 8.2)),
        "ours": ((34.8, 4.0), (75.3, 5.9), (68.3, 6.5), (78.2, 6.0), (43.6, 4.7), (51.3, 8.9), (73.2, 9.1),
                 (53.5, 7.8)),
    },  # fmt: skip
}
"""Paper numbers (normalized mean, standard error) in HELD_OUT order."""
PAPER_AVERAGE = {5: {"fsdt": 21.8, "metamorph": 37.9, "ours": 71.1}, 3: {"metamorph": 30.1, "ours": 57.0}}
OPEN_LOOP_TRAJECTORIES = 3
"""Unseen expert trajectories (outside the demos, best stage first) on which every run's open-loop action
error is measured: a closed-loop score varies a lot between training seeds; this separates fitting the
demonstrations from surviving closed-loop (model/eval/open_loop.py)."""


@dataclass(frozen=True)
class TableConfig:
    shots: int = 5
    """Demonstrations per task (the committed 5- and 3-shot subsets)."""
    methods: str = "ours,fsdt,metamorph"
    """Comma-separated methods: ours, fsdt, metamorph."""
    tasks: tuple[str, ...] = ()
    """Tasks (default: the 8 held-out tasks)."""
    backbone: str = "shipped"
    """Ours: `shipped`, `random` or a backbone directory."""
    metamorph: Path = Path(__file__).parents[1] / "weights" / "metamorph"
    """The meta-trained MetaMorph model: the committed one, or RUN_DIR/model of `metacontroller metamorph`."""
    metamorph_mode: FinetuneMode = "full"
    """MetaMorph fine-tuning: every parameter (`full`) or only the parts outside the transformer (`head`)."""
    steps: int = 1200
    """Optimizer steps of every method's few-shot training (ours and MetaMorph fine-tuning, FS-DT)."""
    batch_size: int = 8
    """Rows per step of the baselines, each of S support + Q query windows (`EpisodeShape`). Ours trains on
    as many query windows per step (8 x 4 = 32), matched against one shared support set."""
    support_windows: int = FinetuneConfig.support_windows
    """Ours: support windows per fine-tuning step, shared by its query windows."""
    dropout: bool = FinetuneConfig.dropout
    """Ours: dropout and drop-path in the frozen backbone while the adapter trains."""
    learning_rate: float = 1e-3
    """Ours (adapter) and FS-DT (from scratch)."""
    state_noise: tuple[float, ...] = (FinetuneConfig.state_noise,)
    """Every method: std of Gaussian noise on the normalized states of the windows it regresses (ours: the
    query windows; the baselines: all), the actions kept (0: off; `perturb_states`). With several levels,
    each training seed trains (or reuses) a run at each and keeps the one with the best selection score."""
    ema: float = 0.0
    """Every method: decay of a moving average of the trained parameters, which selection scores and the
    run keeps (0: off; `FitConfig.ema`)."""
    anchor: float = 0.0
    """Ours: pull of the adapter toward the slots it started from (`FitConfig.anchor`; 0: off)."""
    temperatures: tuple[float, ...] = FinetuneConfig.temperatures
    """Ours: sigma's attention temperatures at serving; with several, the selection states choose one for
    the selected snapshot (`FinetuneConfig.temperatures`)."""
    action_gains: tuple[float, ...] = FinetuneConfig.action_gains
    """Ours: factors on the action head's output before its tanh at serving; with several, the selection
    states choose one after the temperature (`FinetuneConfig.action_gains`)."""
    lora_rank: int | None = FinetuneConfig.lora_rank
    """Ours: rank of the adapter's LoRA factors (None: the backbone's; `FinetuneConfig.lora_rank`)."""
    metamorph_learning_rate: float = 3e-4
    """MetaMorph fine-tuning (lower: every pre-trained weight moves)."""
    select_every: int = 300
    """Score a snapshot on the selection states every this many steps and keep the best (0: the last)."""
    eval_episodes: int = 0
    """Evaluate on the first this many evaluation states only (0: all 20; for smoke tests)."""
    results: Path = Path("results")
    """Output folder: table1-<k>shot.json / .md and the per-cell cache table1-<k>shot/."""
    seed: int = 0
    """Training seed of a cell's first run."""
    train_seeds: int = 1
    """Few-shot training runs per cell (seeds `seed`, `seed + 1`, ...). A cell reports their mean, +- the
    standard error over the runs (over the evaluation states when there is one run)."""
    threads: int = 0
    """torch threads (0: torch's default)."""
    cached_only: bool = False
    """Build the table from the cells already cached with these settings, leaving the others out (–);
    trains nothing."""

    def __post_init__(self) -> None:
        unknown = [m for m in self.method_ids if m not in METHODS]
        if unknown or not self.method_ids:
            raise InvalidInputError(f"methods {self.methods!r}: each must be one of {', '.join(METHODS)}")
        bad = [t for t in self.tasks if t not in TASKS]
        if bad:
            raise InvalidInputError(f"unknown tasks {bad!r} (see `metacontroller suite list`)")
        if not isinstance(self.shots, int) or self.shots < 1:
            raise InvalidInputError(f"shots must be a positive integer, got {self.shots!r}")
        if not isinstance(self.train_seeds, int) or self.train_seeds < 1:
            raise InvalidInputError(f"train_seeds must be a positive integer, got {self.train_seeds!r}")
        if self.eval_episodes < 0:
            raise InvalidInputError(f"eval_episodes must be >= 0, got {self.eval_episodes!r}")
        if not self.state_noise:
            raise InvalidInputError("state_noise needs at least one level")
        for level in self.state_noise:
            check_state_noise(level)
        check_anchor(self.anchor)
        if len(self.state_noise) > 1 and not self.select_every:
            raise InvalidInputError("several state_noise levels need select_every > 0: selection picks one")
        for name in ("temperatures", "action_gains"):
            factors = getattr(self, name)
            check_factors(name, factors)
            if len(factors) > 1 and not self.select_every:
                raise InvalidInputError(f"several {name} need select_every > 0: selection picks one")
        FinetuneConfig(lora_rank=self.lora_rank)  # refuses a bad rank before any cell trains

    @property
    def method_ids(self) -> tuple[str, ...]:
        """Requested methods in the paper's row order."""
        requested = {m.strip() for m in self.methods.split(",") if m.strip()}
        return tuple(m for m in METHODS if m in requested) + tuple(sorted(requested - set(METHODS)))

    @property
    def task_names(self) -> tuple[str, ...]:
        return self.tasks or HELD_OUT

    @property
    def training_seeds(self) -> tuple[int, ...]:
        return tuple(range(self.seed, self.seed + self.train_seeds))

    @property
    def name(self) -> str:
        return f"table1-{self.shots}shot"


def _fit_config(config: TableConfig, learning_rate: float) -> FitConfig:
    return FitConfig(steps=config.steps, batch_size=config.batch_size, learning_rate=learning_rate,
                     select_every=config.select_every, seed=config.seed, ema=config.ema)  # fmt: skip


class Sources:
    """The pre-trained weights a method starts from, loaded once and only when a cell needs them."""

    def __init__(self, config: TableConfig) -> None:
        self.config = config
        self._backbone: Backbone | None = None
        self._metamorph: MetaMorphCheckpoint | None = None

    @property
    def backbone(self) -> Backbone:
        if self._backbone is None:
            self._backbone = load_backbone(self.config.backbone)
        return self._backbone

    @property
    def metamorph(self) -> MetaMorphCheckpoint:
        if self._metamorph is None:
            self._metamorph = MetaMorphCheckpoint.load(self.config.metamorph)
        return self._metamorph

    def weights(self, method: str) -> str:
        """Hash of the weights a method starts from ("" for FS-DT, trained from scratch)."""
        if method == "ours":
            return self.backbone.hash
        if method == "metamorph":
            return MetaMorphCheckpoint.hash(self.config.metamorph)
        return ""


def _query_windows(config: TableConfig) -> int:
    """Ours' query windows per step: as many as the baselines' rows hold."""
    return config.batch_size * EpisodeShape().query


def _settings(config: TableConfig, method: str, task: str, weights: str,
              seeds: tuple[int, ...]) -> dict[str, Any]:
    """Everything a training run's result depends on, but its seed: cached runs are reused only when this
    matches."""
    ids = demo_ids(config.shots)
    dataset = TaskDataset(task, check=False)
    demos = hashlib.sha256(b"".join(dataset.path(i).read_bytes() for i in ids if i in dataset.indices))
    settings = {"method": method, "shots": config.shots, "demo_ids": list(ids),
                "demos": "sha256-" + demos.hexdigest()[:32],
                "steps": config.steps, "batch_size": config.batch_size, "select_every": config.select_every,
                "eval_seeds": list(seeds), "weights": weights}  # fmt: skip
    # Absent when off, so that the cells cached before these options existed stay valid.
    noise = config.state_noise[0] if len(config.state_noise) == 1 else list(config.state_noise)
    settings |= {name: value for name, value in (("ema", config.ema), ("state_noise", noise)) if value}
    if method == "ours":
        settings.update(learning_rate=config.learning_rate, query_windows=_query_windows(config),
                        support_windows=config.support_windows, dropout=config.dropout)  # fmt: skip
        settings |= {"anchor": config.anchor} if config.anchor else {}
        settings |= {"temperatures": list(config.temperatures)} if config.temperatures != (1.0,) else {}
        settings |= {"action_gains": list(config.action_gains)} if config.action_gains != (1.0,) else {}
        settings |= {"lora_rank": config.lora_rank} if config.lora_rank is not None else {}
    elif method == "fsdt":
        settings.update(learning_rate=config.learning_rate, model=asdict(FSDTConfig()))
    else:
        settings.update(learning_rate=config.metamorph_learning_rate, mode=config.metamorph_mode)
    return settings


def train_run(method: str, task: str, config: TableConfig, sources: Sources, cell_dir: Path,
              on_event: Callable[[dict[str, Any]], None] | None = None,
              selection: Selection | None = None) -> tuple[LockstepController, dict[str, Any]]:  # fmt: skip
    """One few-shot training run at the config's one state-noise level, its snapshots scored by `selection`
    (default: the protocol's): the trained method's controller and its training metrics. Ours saves its
    adapter in `cell_dir`."""
    (state_noise,) = config.state_noise
    demos = demonstrations(task, demo_ids(config.shots))
    if method == "ours":
        backbone = sources.backbone
        finetune_config = FinetuneConfig(steps=config.steps, learning_rate=config.learning_rate,
                                         batch_size=_query_windows(config), seed=config.seed,
                                         support_windows=config.support_windows, dropout=config.dropout,
                                         select_every=config.select_every, ema=config.ema,
                                         state_noise=state_noise, anchor=config.anchor,
                                         temperatures=config.temperatures,
                                         action_gains=config.action_gains,
                                         lora_rank=config.lora_rank)  # fmt: skip
        adapter = finetune_on_task(backbone, task, config.shots, finetune_config, on_event=on_event,
                                   selection=selection)  # fmt: skip
        adapter.save(cell_dir / f"{task}-{config.seed}.safetensors")
        return task_runtime(backbone, adapter, task, demos).new_group(), dict(adapter.metadata["metrics"])
    spec = embodiment_spec(TASKS[task].embodiment)
    scored_on = selection or protocol_selection()

    def select(controller: LockstepController) -> float:
        return scored_on.score(rollout(task, controller, scored_on.seeds))

    chosen = select if config.select_every else None
    if method == "fsdt":
        return train_fsdt(spec, demos, FSDTConfig(), _fit_config(config, config.learning_rate), select=chosen,
                          on_event=on_event, state_noise=state_noise)  # fmt: skip
    fit_config = _fit_config(config, config.metamorph_learning_rate)
    return finetune_metamorph(sources.metamorph, spec, demos, fit_config, mode=config.metamorph_mode,
                              select=chosen, on_event=on_event, state_noise=state_noise)  # fmt: skip


def _summarize(runs: list[dict[str, Any]], seeds: list[int], settings: dict[str, Any]) -> dict[str, Any]:
    """A cell: the mean over its training runs, +- the standard error over them (with one run: its own,
    over the evaluation states)."""

    def mean_and_stderr(quantity: str) -> dict[str, float]:
        values = np.array([r[f"{quantity}_mean"] for r in runs])
        stderr = values.std(ddof=1) / np.sqrt(len(values)) if len(runs) > 1 else runs[0][f"{quantity}_stderr"]
        return {f"{quantity}_mean": float(values.mean()), f"{quantity}_stderr": float(stderr)}

    # Runs cached before open-loop errors were recorded have none.
    open_loop = [r["open_loop"] for r in runs if "open_loop" in r]
    errors = {"open_loop_mse": float(np.mean([e["mse"] for e in open_loop])),
              "open_loop_zero_mse": open_loop[0]["zero_mse"]} if open_loop else {}  # fmt: skip
    # The cell file keeps each run whole; the table leaves out the initial loss of every candidate slot,
    # up to a third of its bytes, which the tracked tree (under 64 MiB) cannot spare.
    slim = [{**r, "train": {k: v for k, v in r["train"].items() if k != "initial_losses"}} for r in runs]
    return {**mean_and_stderr("normalized"), **mean_and_stderr("return"), **errors, "seeds": list(seeds),
            "train_seeds": [r["seed"] for r in runs], "expert": runs[0]["expert"],
            "random": runs[0]["random"], "runs": slim, "settings": settings}  # fmt: skip


def _write_json(path: Path, data: dict[str, Any], compress: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # Compact: these files are the cache and the record, the markdown is the view, and the tree must stay
    # under the 64 MiB a device run carries (indented, results/ was a third larger).
    blob = (json.dumps(data, separators=(",", ":")) + "\n").encode()
    if compress:
        blob = gzip.compress(blob, mtime=0)
    write_atomically(path, lambda tmp: Path(tmp).write_bytes(blob))


def _read_cell(path: Path) -> dict[str, Any]:
    """A cached cell (`<task>.json.gz`), or the plain `<task>.json` written before cells were compressed;
    {} if neither exists."""
    if path.exists():
        return json.loads(gzip.decompress(path.read_bytes()))
    plain = path.with_suffix("")
    return json.loads(plain.read_text()) if plain.exists() else {}


def _write_cell(path: Path, data: dict[str, Any]) -> None:
    """Gzipped: a cell is mostly its runs' returns, curves and candidate losses, and compressed the committed
    cells took 2.3x fewer bytes of the 64 MiB a device run carries."""
    _write_json(path, data, compress=True)
    path.with_suffix("").unlink(missing_ok=True)  # its plain predecessor, if any: this file holds its runs


class _Uncached(Exception):
    """A cell that `cached_only` leaves out."""


def _cell_runs(method: str, task: str, config: TableConfig, sources: Sources, seeds: list[int], path: Path,
               settings: dict[str, Any], event: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    """One cell: its training runs, each reused from `path` when cached with these settings, else trained,
    evaluated and added there."""
    cached = _read_cell(path)
    runs = {r["seed"]: r for r in cached.get("runs", [])} if cached.get("settings") == settings else {}
    for seed in config.training_seeds:
        if seed in runs:
            event({"cached": str(path), "seed": seed})
            continue
        if config.cached_only:
            raise _Uncached(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        controller, train = train_run(method, task, replace(config, seed=seed), sources, path.parent, event)
        returns = rollout(task, controller, seeds)
        result = score(task, returns)
        unseen = unseen_trajectories(task, demo_ids(config.shots), OPEN_LOOP_TRAJECTORIES)
        runs[seed] = {"seed": seed, "normalized_mean": result.normalized_mean,
                      "normalized_stderr": result.normalized_stderr, "return_mean": returns.mean,
                      "return_stderr": returns.stderr, "returns": list(returns.returns),
                      "expert": result.expert, "random": result.random, "train": train}  # fmt: skip
        if unseen:  # a dataset of nothing but the demos has no trajectory to compare with
            runs[seed]["open_loop"] = {**asdict(open_loop_error(controller, unseen)),
                                       "trajectories": [t.meta.index for t in unseen]}  # fmt: skip
        # Runs of seeds this invocation did not ask for stay in the file.
        _write_cell(path, {"settings": settings, "runs": [runs[k] for k in sorted(runs)]})
        event({"seed": seed, "normalized_mean": result.normalized_mean, "return_mean": returns.mean})
    return _summarize([runs[k] for k in config.training_seeds], seeds, settings)


def _task_cell(method: str, task: str, config: TableConfig, sources: Sources, weights: str,
               seeds: list[int], event: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    """One cell. With several state-noise levels, each level's runs are a cell of their own, cached in
    <method>/state-noise-<level>/, and each training seed keeps the level whose run has the best selection
    score (never the evaluation states); ours' kept adapter is copied to <method>/."""
    cell_dir = config.results / config.name / method
    if method == "ours" and config.lora_rank == sources.backbone.config.lora_rank:
        config = replace(config, lora_rank=None)  # the backbone's own rank is the default: the same cells

    def settings(config: TableConfig) -> dict[str, Any]:
        return json.loads(json.dumps(_settings(config, method, task, weights, tuple(seeds))))

    if len(config.state_noise) == 1:
        path = cell_dir / f"{task}.json.gz"
        return _cell_runs(method, task, config, sources, seeds, path, settings(config), event)
    levels = {}
    for level in config.state_noise:
        single = replace(config, state_noise=(level,))
        path = cell_dir / f"state-noise-{level}" / f"{task}.json.gz"
        levels[level] = {r["seed"]: r for r in _cell_runs(method, task, single, sources, seeds, path,
                                                          settings(single), event)["runs"]}  # fmt: skip
    runs = []
    for seed in config.training_seeds:
        selection = {level: runs_at[seed]["train"]["selection_score"] for level, runs_at in levels.items()}
        level = max(selection, key=lambda k: selection[k])
        run = levels[level][seed]
        chosen = {"state_noise": level, "state_noise_selection": {str(k): v for k, v in selection.items()}}
        runs.append({**run, "train": {**run["train"], **chosen}})
        adapter = cell_dir / f"state-noise-{level}" / f"{task}-{seed}.safetensors"
        if adapter.exists():  # a cached run's adapter may not have been kept (.gitignore)
            shutil.copyfile(adapter, cell_dir / adapter.name)
    return _summarize(runs, seeds, settings(config))


def run_table(config: TableConfig, command: str = "",
              on_event: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Compute (or reuse) every requested (method, task) cell; write RESULTS/table1-<k>shot.json and .md.

    The table is the view of RESULTS' whole cache: the cells of other methods and held-out tasks already
    cached there with the same settings are read back too, so that refreshing one cell keeps the rest."""
    if config.threads:
        torch.set_num_threads(config.threads)
    seeds = load_splits().eval_seeds[: config.eval_episodes or None]
    sources = Sources(config)
    tasks = tuple(dict.fromkeys(HELD_OUT + config.task_names))
    methods: dict[str, Any] = {}
    for method, weights in _table_methods(config, sources).items():
        cells: dict[str, Any] = {}
        for task in tasks:
            requested = method in config.method_ids and task in config.task_names
            event = _tagged(on_event if requested else None, method, task)
            cell_config = config if requested else replace(config, cached_only=True)
            try:
                cells[task] = _task_cell(method, task, cell_config, sources, weights, seeds, event)
            except _Uncached as uncached:
                event({"left_out": str(uncached)})
        if not cells:
            continue
        means = [c["normalized_mean"] for c in cells.values()]
        methods[method] = {"name": METHODS[method], "tasks": cells,
                           "average": {"normalized_mean": float(np.mean(means)), "tasks": len(means)}}
    shown = {t for row in methods.values() for t in row["tasks"]}
    table = {"table": config.name, "shots": config.shots, "command": command,
             "date": datetime.now(UTC).isoformat(timespec="seconds"),
             "tasks": [t for t in tasks if t in shown or t in config.task_names],
             "eval_seeds": list(seeds), "train_seeds": list(config.training_seeds), "methods": methods,
             "paper": paper_rows(config.shots)}  # fmt: skip
    _write_json(config.results / f"{config.name}.json", table)
    (config.results / f"{config.name}.md").write_text(markdown(table))
    return table


def _tagged(on_event: Callable[[dict[str, Any]], None] | None, method: str,
            task: str) -> Callable[[dict[str, Any]], None]:
    """A cell's events, tagged with its method and task (dropped without `on_event`)."""

    def event(e: dict[str, Any]) -> None:
        if on_event is not None:
            on_event({"method": method, "task": task, **e})

    return event


def _table_methods(config: TableConfig, sources: Sources) -> dict[str, str]:
    """The table's methods, in the paper's row order, with the hash of the weights each starts from: the
    requested ones, and every other whose cells RESULTS holds (left out if its weights cannot be loaded:
    nobody asked for it)."""
    methods = {}
    for method in METHODS:
        if method in config.method_ids:
            methods[method] = sources.weights(method)
        elif (config.results / config.name / method).is_dir():
            try:
                methods[method] = sources.weights(method)
            except FileNotFoundError:
                continue
    return methods


def paper_rows(shots: int) -> dict[str, Any]:
    """The paper's rows for this shot count: method -> {task: [mean, stderr]}, average."""
    return {m: {"tasks": {t: list(v) for t, v in zip(HELD_OUT, rows, strict=True)},
                "average": PAPER_AVERAGE[shots][m]}
            for m, rows in PAPER.get(shots, {}).items()}  # fmt: skip


def _cell(mean: float, stderr: float | None) -> str:
    return f"{mean:.1f} ± {stderr:.1f}" if stderr is not None else f"{mean:.1f}"


def markdown(table: dict[str, Any]) -> str:
    """The paper's layout: methods as rows, the 8 held-out tasks and the average as columns."""
    run = set(table["tasks"])
    header = "| method | " + " | ".join(COLUMNS) + " | avg. |"
    lines = [
        f"# Table 1: {table['shots']}-shot behaviour cloning (normalized score, mean ± s.e.)",
        "",
        f"Command: `{table['command']}`  ",
        f"Date: {table['date']}  ",
        f"Evaluation: {len(table['eval_seeds'])} initial states per task; selection on the separate "
        f"selection states; {len(table['train_seeds'])} training run(s) per cell"
        + (", ± over the runs." if len(table["train_seeds"]) > 1 else ", ± over the evaluation states."),
        "",
        header,
        "|---" * (len(COLUMNS) + 2) + "|",
    ]
    for method, row in table["methods"].items():
        cells = [_cell(row["tasks"][t]["normalized_mean"], row["tasks"][t]["normalized_stderr"])
                 if t in row["tasks"] else "–" for t in HELD_OUT]  # fmt: skip
        average = row["average"]
        partial = "" if average["tasks"] == len(HELD_OUT) else f" ({average['tasks']}/{len(HELD_OUT)})"
        mean = f"{average['normalized_mean']:.1f}{partial}"
        lines.append(f"| {METHODS[method]} | " + " | ".join(cells) + f" | {mean} |")
    for method, row in table["paper"].items():
        cells = [_cell(*row["tasks"][t]) for t in HELD_OUT]
        lines.append(f"| *paper: {METHODS[method]}* | " + " | ".join(cells) + f" | {row['average']:.1f} |")
    lines += _open_loop_table(table)
    missing = [t for t in table["tasks"] if t not in HELD_OUT]
    if missing:
        lines += ["", f"Tasks outside the paper's columns: {', '.join(missing)} (in the JSON only)."]
    elif run != set(HELD_OUT) or any(set(row["tasks"]) != run for row in table["methods"].values()):
        lines += ["", "–: not run; the average is over the tasks run."]
    return "\n".join(lines) + "\n"


def _open_loop_table(table: dict[str, Any]) -> list[str]:
    """Open-loop action MSE per cell (mean over its runs that recorded one), with the zero policy's."""
    rows = {m: {t: c["open_loop_mse"] for t, c in row["tasks"].items() if "open_loop_mse" in c}
            for m, row in table["methods"].items()}  # fmt: skip
    if not any(rows.values()):
        return []
    zero = {t: c["open_loop_zero_mse"] for row in table["methods"].values() for t, c in row["tasks"].items()
            if "open_loop_zero_mse" in c}  # fmt: skip
    lines = ["", f"Open-loop action MSE on {OPEN_LOOP_TRAJECTORIES} unseen expert trajectories per task (the "
             "policy fed the expert's states; lower is better):", "",
             "| method | " + " | ".join(COLUMNS) + " |", "|---" * (len(COLUMNS) + 1) + "|"]  # fmt: skip
    for label, errors in [(METHODS[m], e) for m, e in rows.items()] + [("*zero policy*", zero)]:
        cells = [f"{errors[t]:.4f}" if t in errors else "–" for t in HELD_OUT]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines
