"""The meta-trained backbone: weights + config + which adapter slot each seen embodiment and task owns.

On disk (a directory): `config.json` (model config, slot maps, per-embodiment token kinds and normalizers,
dataset hash, training summary) and `model.safetensors` (fp32, or fp16 where marked). The hash of the
weights file identifies the backbone; every adapter records it and is refused by any other backbone.
"""

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from metacontroller.model.atomic import write_atomically
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.model import MetaController

SHIPPED = Path(__file__).parent / "shipped"
"""Where the project's own meta-trained backbone is committed."""


def any_task_name(embodiment: str) -> str:
    """Name of an embodiment's task-agnostic slot in `Backbone.tasks` (`walker-*`)."""
    return f"{embodiment}-*"


@dataclass(frozen=True)
class SeenEmbodiment:
    slot: int
    kinds: tuple[int, ...]
    """Token kind ids, in token order: a new robot with the same layout starts from this slot."""
    normalizer: dict[str, Any] | None = None
    """`Normalizer.to_dict()` of the robot's tokens in meta-training (fine-tuning it again keeps it)."""
    id: str | None = None
    """The robot's `EmbodimentSpec.id` (a hash of its compiled MJCF): a robot with this id is this one."""


@dataclass
class Backbone:
    model: MetaController
    config: ModelConfig
    hash: str
    embodiments: dict[str, SeenEmbodiment] = field(default_factory=dict)
    tasks: dict[str, int] = field(default_factory=dict)
    """Task name (EMBODIMENT-TASK) -> task slot; EMBODIMENT-* names a task-agnostic slot (see TrainConfig)."""
    info: dict[str, Any] = field(default_factory=dict)
    """Free-form provenance: dataset hash, steps trained, losses."""

    @classmethod
    def random(cls, config: ModelConfig | None = None, seed: int = 0) -> "Backbone":
        """An untrained backbone (development and tests): shared weights drawn from `seed`."""
        config = config or ModelConfig.small(dropout=0.0, drop_path=0.0)
        torch.manual_seed(seed)
        model = MetaController(config).eval()
        digest = hashlib.sha256(json.dumps([config.to_dict(), seed], sort_keys=True).encode()).hexdigest()
        return cls(model=model, config=config, hash=f"random-{digest[:16]}")

    @classmethod
    def load(cls, directory: str | Path, device: str = "cpu") -> "Backbone":
        directory = Path(directory)
        meta = json.loads((directory / "config.json").read_text())
        config = ModelConfig.from_dict(meta["model"])
        model = MetaController(config)
        weights = directory / "model.safetensors"
        state = {k: v.float() for k, v in load_file(weights, device=device).items()}
        model.load_state_dict(state)
        embodiments = {
            name: SeenEmbodiment(slot=e["slot"], kinds=tuple(e["kinds"]), normalizer=e.get("normalizer"),
                                 id=e.get("id"))
            for name, e in meta.get("embodiments", {}).items()
        }
        return cls(
            model=model.to(device).eval(),
            config=config,
            hash=file_hash(weights),
            embodiments=embodiments,
            tasks=dict(meta.get("tasks", {})),
            info=meta.get("info", {}),
        )

    def save(self, directory: str | Path, half: bool = False) -> str:
        """Write atomically (temp files + rename); returns the new hash."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        dtype = torch.float16 if half else torch.float32
        state = {k: v.detach().to("cpu", dtype).contiguous() for k, v in self.model.state_dict().items()}
        meta = {
            "model": self.config.to_dict(),
            "embodiments": {
                name: {"slot": e.slot, "kinds": list(e.kinds), "normalizer": e.normalizer, "id": e.id}
                for name, e in self.embodiments.items()
            },
            "tasks": self.tasks,
            "info": self.info,
        }
        weights = directory / "model.safetensors"
        write_atomically(weights, lambda tmp: save_file(state, tmp))
        write_atomically(
            directory / "config.json", lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1))
        )
        self.hash = file_hash(weights)
        return self.hash


def file_hash(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return "sha256-" + digest.hexdigest()[:32]


def load_backbone(source: str = "shipped", device: str = "cpu") -> Backbone:
    """`shipped` (the committed backbone), `random` (untrained, for development) or a directory."""
    if source == "random":
        return Backbone.random()
    directory = SHIPPED if source == "shipped" else Path(source)
    if not (directory / "config.json").exists():
        raise FileNotFoundError(f"no backbone at {directory} (expected config.json and model.safetensors)")
    return Backbone.load(directory, device=device)
