"""MetaMorph-style baseline: a modular transformer over joint-level tokens, shared across embodiments.

As in MetaMorph (Gupta et al., 2022), the policy is Markovian: at each step the tokens of the current state
attend to each other (across joints, bidirectionally), and a shared per-token head gives each joint's
action. Token inputs are the project's joint-level tokens; each token kind has its own shared projection,
a learned embedding of the token's index is shared by every embodiment (MetaMorph's limb-order position
embedding) and actuated tokens get a learned vector, so one network serves every robot, seen or not.

Meta-training is behaviour cloning on the training tasks' datasets through the same episodic sampler and
budget as our backbone (`TrainConfig`'s steps, batch, windows and schedule), with task identity NOT given:
the policy must infer the task from the state. Few-shot adaptation fine-tunes on the k demonstrations,
either every parameter (`full`) or only the parts outside the transformer (`head`: token projections,
embeddings and the action head).
"""

import copy
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from metacontroller.model.atomic import write_atomically
from metacontroller.model.data.episodes import Demo, EpisodeShape, sample_episodes, tokenize
from metacontroller.model.embodiment import MAX_TOKENS, TOKEN_FEATURES, EmbodimentSpec, Normalizer
from metacontroller.model.errors import InvalidDataError
from metacontroller.model.eval.baselines.common import TokenController, bc_loss, windows
from metacontroller.model.nn.batch import GLOBAL, HINGE, SLIDE, EpisodeBatch
from metacontroller.model.nn.blocks import Stack, dropout
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.train.loop import FitConfig, fit
from metacontroller.model.train.meta import MetaDataset, TrainConfig
from metacontroller.model.weights.backbone import file_hash

FORMAT = "metacontroller.baseline.metamorph/v1"
FinetuneMode = Literal["full", "head"]


@dataclass(frozen=True)
class MetaMorphConfig:
    hidden: int = 128
    """Hidden size (our CPU backbone's)."""
    heads: int = 4
    blocks: int = 6
    """Transformer blocks: about as many as our backbone's state path and policy together (4 stacks x 2)."""
    dropout: float = 0.1
    max_tokens: int = MAX_TOKENS

    def model_config(self) -> ModelConfig:
        return ModelConfig(hidden=self.hidden, heads=self.heads, blocks=self.blocks, dropout=self.dropout,
                           drop_path=0.0, max_tokens=self.max_tokens)  # fmt: skip


class MetaMorph(nn.Module):
    def __init__(self, config: MetaMorphConfig) -> None:
        super().__init__()
        D = config.hidden
        self.config = config
        self.proj_slide = nn.Linear(TOKEN_FEATURES, D)
        self.proj_hinge = nn.Linear(TOKEN_FEATURES, D)
        self.proj_global = nn.Linear(TOKEN_FEATURES, D)
        self.position_embedding = nn.Parameter(torch.randn(config.max_tokens, D) * 0.02)
        self.actuated_embedding = nn.Parameter(torch.randn(D) * 0.02)
        self.trunk = Stack(config.model_config(), n_slots=0)
        self.head = nn.Linear(D, 1)

    def forward(self, states: torch.Tensor, kind: torch.Tensor, actuated: torch.Tensor,
                position: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
        """states (B, M, J, 3) at M independent steps, layout (B, J) -> per-token actions (B, M, J).

        Packed instances (`group`) attend only within themselves; padding (kind -1) embeds to 0.
        """
        B, M, J, _ = states.shape
        k = kind.view(B, 1, J, 1)
        x = torch.where(k == SLIDE, self.proj_slide(states),
                        torch.where(k == HINGE, self.proj_hinge(states),
                                    torch.where(k == GLOBAL, self.proj_global(states), 0.0)))  # (B, M, J, D)
        token = self.position_embedding[position] + actuated.unsqueeze(-1) * self.actuated_embedding
        x = dropout(x + token.unsqueeze(1), self.config.dropout, self.training)  # token: (B, J, D)
        same = (group.unsqueeze(2) == group.unsqueeze(1)) & (group != -1).unsqueeze(1)  # (B, J, J)
        # A padding token attends to itself only, so no row of the mask is empty (SDPA would give NaN).
        mask = same | torch.eye(J, dtype=torch.bool, device=states.device)
        mask = mask.unsqueeze(1).expand(B, M, J, J).reshape(B * M, 1, J, J)  # (B*M, 1, J, J)
        y = self.trunk(x, mask=mask)  # (B, M, J, D)
        return torch.tanh(self.head(y)).squeeze(-1)  # (B, M, J)

    def loss(self, batch: EpisodeBatch) -> torch.Tensor:
        """BC loss over every step of every window of the batch (each step is an independent sample)."""
        states, actions, valid = windows(batch)
        B, N, T, J, F = states.shape
        pred = self(states.reshape(B, N * T, J, F), batch.kind, batch.actuated, batch.position, batch.group)
        return bc_loss(pred.view(B, N, T, J), actions, valid, batch.actuated)


@dataclass
class MetaMorphCheckpoint:
    """Weights + config + the normalizers of the embodiments seen in meta-training."""

    model: MetaMorph
    normalizers: dict[str, Normalizer] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def save(self, directory: Path) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.model.state_dict().items()}
        meta = {"type": FORMAT, "model": asdict(self.model.config),
                "normalizers": {e: n.to_dict() for e, n in self.normalizers.items()}, "info": self.info}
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
        normalizers = {e: Normalizer.from_dict(n) for e, n in meta["normalizers"].items()}
        return cls(model.eval(), normalizers, meta.get("info", {}))

    @staticmethod
    def hash(directory: Path) -> str:
        return file_hash(directory / "model.safetensors")


@dataclass(frozen=True)
class MetaMorphTrainConfig:
    """Meta-training of the MetaMorph baseline. Budget defaults are our backbone's (`TrainConfig`): the same
    optimizer steps x rows per step, each row the same S + Q windows of T steps from the same sampler."""

    run_dir: Path = Path("runs/metamorph")
    """Resumable checkpoint.pt here; the trained model in RUN_DIR/model."""
    steps: int = TrainConfig.steps
    batch_size: int = TrainConfig.batch_size
    learning_rate: float = TrainConfig.learning_rate
    warmup: int = TrainConfig.warmup
    grad_clip: float = TrainConfig.grad_clip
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
    """Training tasks (default: every training task that has data)."""
    datasets: Path | None = None
    """Dataset root (default: the repository's datasets/)."""
    checkpoint_every: int = 500
    log_every: int = 50
    seed: int = 0
    device: str = "cpu"
    threads: int = 0
    """torch intra-op threads (0: torch's default)."""


def meta_train(config: MetaMorphTrainConfig,
               on_event: Callable[[dict[str, Any]], None] | None = None) -> MetaMorphCheckpoint:
    """Behaviour-clone MetaMorph on every training task, without task identity; save RUN_DIR/model."""
    if config.threads:
        torch.set_num_threads(config.threads)
    data = MetaDataset.load(config.tasks, config.datasets)
    torch.manual_seed(config.seed)
    model = MetaMorph(MetaMorphConfig(hidden=config.hidden, heads=config.heads, blocks=config.blocks,
                                      dropout=config.dropout))
    shape = EpisodeShape(config.support, config.query, config.history, config.pack_tokens)
    fit_config = FitConfig(steps=config.steps, batch_size=config.batch_size,
                           learning_rate=config.learning_rate, warmup=config.warmup, decay=True,
                           grad_clip=config.grad_clip, seed=config.seed, event_every=config.log_every,
                           checkpoint_every=config.checkpoint_every, device=config.device)  # fmt: skip
    config.run_dir.mkdir(parents=True, exist_ok=True)

    def sample(rng: np.random.Generator) -> EpisodeBatch:
        return data.sample(config.batch_size, shape, rng)

    metrics = fit(model, model.parameters(), sample, model.loss, fit_config, on_event=on_event,
                  checkpoint=config.run_dir / "checkpoint.pt")  # fmt: skip
    info = {"tasks": data.task_names, "dataset_hash": data.digest, "metrics": metrics,
            "train_config": {k: str(v) for k, v in asdict(config).items()}}  # fmt: skip
    normalizers = {e: Normalizer.from_dict(n) for e, n in data.normalizers.items()}
    checkpoint = MetaMorphCheckpoint(model, normalizers, info)
    checkpoint.save(config.run_dir / "model")
    return checkpoint


class MetaMorphController(TokenController):
    def __init__(self, model: MetaMorph, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        super().__init__(spec, normalizer)
        self.model = model
        J = spec.num_tokens
        # kind, actuated, position, group of one unpacked instance: (1, J) each.
        self.layout = (torch.from_numpy(spec.kind_ids).view(1, J),
                       torch.from_numpy(spec.actuated_mask).view(1, J),
                       torch.arange(J).view(1, J), torch.zeros(1, J, dtype=torch.long))  # fmt: skip

    def predict(self, state: torch.Tensor) -> torch.Tensor:
        return self.model(state[None, None], *self.layout)[0, 0]


def head_parameters(model: MetaMorph) -> list[nn.Parameter]:
    """The `head` fine-tuning mode's parameters: everything outside the shared transformer."""
    return [p for name, p in model.named_parameters() if not name.startswith("trunk.")]


def finetune_metamorph(
    checkpoint: MetaMorphCheckpoint,
    spec: EmbodimentSpec,
    demos: Sequence[Demo],
    fit_config: FitConfig,
    mode: FinetuneMode = "full",
    select: Callable[[MetaMorphController], float] | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[MetaMorphController, dict[str, Any]]:
    """Fine-tune a copy of the meta-trained model on `demos` with our fine-tuning's sampler and batch.

    A seen embodiment keeps its meta-training normalizer (the one the model learned with); an unseen one
    gets one fitted on the demos, as our fine-tuning does.
    """
    normalizer = checkpoint.normalizers.get(spec.name)
    data = tokenize(spec, demos, normalizer)
    torch.manual_seed(fit_config.seed)
    model = copy.deepcopy(checkpoint.model)
    trainable = set(map(id, head_parameters(model))) if mode == "head" else None
    for p in model.parameters():
        p.requires_grad_(trainable is None or id(p) in trainable)
    shape, B = EpisodeShape(), fit_config.batch_size

    def sample(rng: np.random.Generator) -> EpisodeBatch:
        return sample_episodes([data] * B, [0] * B, [0] * B, shape, rng)

    controller = MetaMorphController(model, spec, normalizer or Normalizer.from_dict(data.normalizer))
    metrics = fit(model, model.parameters(), sample, model.loss, fit_config,
                  select=(lambda: select(controller)) if select else None, on_event=on_event)  # fmt: skip
    metrics["mode"] = mode
    return controller, metrics
