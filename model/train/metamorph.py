"""Meta-training of the MetaMorph baseline: behaviour cloning on every training task, task identity NOT
given (the policy must infer the task from the state), through the same episodic sampler and budget as our
backbone (`TrainConfig`'s steps, batch, windows and schedule). Like ours, it reads the datasets through the
suite or through a catalog file (`metacontroller train --write-catalog`), so it also runs without MuJoCo.
"""

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from metacontroller.model.atomic import write_atomically
from metacontroller.model.data.episodes import EpisodeShape
from metacontroller.model.errors import InvalidDataError
from metacontroller.model.nn.batch import EpisodeBatch
from metacontroller.model.nn.metamorph import MetaMorph, MetaMorphConfig
from metacontroller.model.train.loop import FitConfig, fit
from metacontroller.model.train.meta import MetaDataset, TrainConfig
from metacontroller.model.weights.backbone import file_hash

FORMAT = "metacontroller.baseline.metamorph/v1"


@dataclass
class MetaMorphCheckpoint:
    """Weights + config + the normalizers (`Normalizer.to_dict()`) of the embodiments it was trained on."""

    model: MetaMorph
    normalizers: dict[str, dict] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def save(self, directory: Path, half: bool = False) -> None:
        """With `half`, floating-point weights are stored as float16 (half the size); `load` upcasts."""
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: (v.half() if half and v.is_floating_point() else v).detach().cpu().contiguous()
                 for k, v in self.model.state_dict().items()}  # fmt: skip
        meta = {"type": FORMAT, "model": asdict(self.model.config), "normalizers": self.normalizers,
                "info": self.info}  # fmt: skip
        write_atomically(directory / "model.safetensors", lambda tmp: save_file(state, tmp))
        text = json.dumps(meta, indent=1)
        write_atomically(directory / "config.json", lambda tmp: Path(tmp).write_text(text))

    @classmethod
    def load(cls, directory: Path) -> "MetaMorphCheckpoint":
        path = directory / "config.json"
        if not path.exists():
            raise FileNotFoundError(f"no MetaMorph model at {directory} (run `metacontroller metamorph`)")
        meta = json.loads(path.read_text())
        if meta.get("type") != FORMAT:
            raise InvalidDataError(f"{path} is not a {FORMAT} checkpoint (type {meta.get('type')!r})")
        model = MetaMorph(MetaMorphConfig(**meta["model"]))
        model.load_state_dict(load_file(str(directory / "model.safetensors")))
        return cls(model.eval(), meta["normalizers"], meta.get("info", {}))

    @staticmethod
    def hash(directory: Path) -> str:
        return file_hash(directory / "model.safetensors")


@dataclass(frozen=True)
class MetaMorphTrainConfig:
    """Budget defaults are our backbone's (`TrainConfig`): the same optimizer steps x rows per step, each row
    the same S + Q windows of T steps from the same sampler."""

    run_dir: Path = Path("runs/metamorph")
    """Resumable checkpoint.pt here; the trained model in RUN_DIR/model."""
    steps: int = TrainConfig.steps
    batch_size: int = TrainConfig.batch_size
    learning_rate: float = TrainConfig.learning_rate
    warmup: int = TrainConfig.warmup
    grad_clip: float = TrainConfig.grad_clip
    bf16: bool = False
    """bf16 autocast (as `metacontroller train --bf16`)."""
    hidden: int = 128
    heads: int = 4
    blocks: int = 6
    dropout: float = 0.1
    support: int = TrainConfig.support
    query: int = TrainConfig.query
    history: int = 10
    """Window length T of the sampler (the policy itself is per step)."""
    pack_tokens: int = TrainConfig.pack_tokens
    tasks: tuple[str, ...] = ()
    """Training tasks (default: as ours, `MetaDataset.load`)."""
    datasets: Path | None = None
    """Dataset root (default: the repository's datasets/)."""
    catalog: Path | None = None
    """Read the tasks and robots from this catalog file (`metacontroller train --write-catalog`) instead of
    the suite: then training needs no MuJoCo."""
    max_minutes: float = 0.0
    """Stop after this many minutes of training (checkpointed, model written); 0: no limit."""
    init: Path | None = None
    """Without a checkpoint, start from this MetaMorph model's weights (e.g. one brought back from a GPU)."""
    half: bool = False
    """Write RUN_DIR/model in float16 (half the size; loading upcasts, as `metacontroller train --half`)."""
    checkpoint_every: int = 500
    log_every: int = 50
    seed: int = 0
    device: str = "cpu"
    threads: int = 0
    """torch intra-op threads (0: torch's default)."""
    loader_workers: int = TrainConfig.loader_workers
    """Processes that sample batches ahead of the training step (0: in the loop)."""


def meta_train(config: MetaMorphTrainConfig,
               on_event: Callable[[dict[str, Any]], None] | None = None) -> MetaMorphCheckpoint:
    """Behaviour-clone MetaMorph on every training task, without task identity; save RUN_DIR/model."""
    if config.threads:
        torch.set_num_threads(config.threads)
    data = MetaDataset.load(config.tasks, config.datasets, config.catalog)
    torch.manual_seed(config.seed)
    model = MetaMorph(MetaMorphConfig(hidden=config.hidden, heads=config.heads, blocks=config.blocks,
                                      dropout=config.dropout))
    if config.init:  # a checkpoint in RUN_DIR, if any, still wins: fit() resumes from it
        model.load_state_dict(MetaMorphCheckpoint.load(config.init).model.state_dict())
    shape = EpisodeShape(config.support, config.query, config.history, config.pack_tokens)
    fit_config = FitConfig(steps=config.steps, batch_size=config.batch_size,
                           learning_rate=config.learning_rate, warmup=config.warmup, decay=True,
                           grad_clip=config.grad_clip, seed=config.seed, event_every=config.log_every,
                           checkpoint_every=config.checkpoint_every, bf16=config.bf16, device=config.device,
                           max_minutes=config.max_minutes, loader_workers=config.loader_workers)  # fmt: skip
    config.run_dir.mkdir(parents=True, exist_ok=True)

    def sample(rng: np.random.Generator) -> EpisodeBatch:
        return data.sample(config.batch_size, shape, rng)

    metrics = fit(model, model.parameters(), sample, model.loss, fit_config, on_event=on_event,
                  checkpoint=config.run_dir / "checkpoint.pt")  # fmt: skip
    info = {"tasks": data.task_names, "dataset_hash": data.digest, "metrics": metrics,
            "train_config": {k: str(v) for k, v in asdict(config).items()}}  # fmt: skip
    checkpoint = MetaMorphCheckpoint(model, data.normalizers, info)
    checkpoint.save(config.run_dir / "model", half=config.half)
    return checkpoint
