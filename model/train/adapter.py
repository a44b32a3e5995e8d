"""A fine-tuned adapter: only the adaptive tensors of one (embodiment, task), plus what serving needs.

One safetensors file. Its header metadata holds a JSON document under "metacontroller.adapter": format
tag, base backbone hash, embodiment id, task, LoRA rank, the embodiment's normalization statistics and
training metrics. Written atomically, so a reader never sees a partial file.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from metacontroller.model.atomic import write_atomically
from metacontroller.model.errors import AdapterMismatchError, InvalidDataError
from metacontroller.model.nn.inference import is_positive_number

FORMAT = "metacontroller.adapter/v1"
METADATA_KEY = "metacontroller.adapter"


@dataclass
class Adapter:
    tensors: dict[str, torch.Tensor]
    metadata: dict[str, Any] = field(default_factory=dict)
    """backbone_hash, embodiment_id, task, lora_rank, normalizer, metrics, ..."""

    @property
    def backbone_hash(self) -> str:
        return str(self.metadata["backbone_hash"])

    @property
    def lora_rank(self) -> int:
        """Rank of the adapter's LoRA factors (fine-tuning may choose one other than the backbone's)."""
        value = self.metadata.get("lora_rank")
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise InvalidDataError(f"adapter lora_rank must be a positive integer, got {value!r}")
        return value

    @property
    def matching_temperature(self) -> float:
        """sigma's attention temperature at serving (`prepare`); 1 for adapters written before it existed."""
        return self._serving_factor("matching_temperature")

    @property
    def action_gain(self) -> float:
        """Factor on the action head's output before its tanh at serving; 1 for adapters written before it
        existed."""
        return self._serving_factor("action_gain")

    def _serving_factor(self, key: str) -> float:
        """A positive serving factor of the metadata, 1 when absent (adapters written before it existed)."""
        value = self.metadata.get(key, 1.0)
        if not is_positive_number(value):
            raise InvalidDataError(f"adapter {key} must be a positive number, got {value!r}")
        return float(value)

    def save(self, path: str | Path) -> None:
        path = Path(path)
        header = {METADATA_KEY: json.dumps({"format": FORMAT, **self.metadata})}
        tensors = {k: v.contiguous() for k, v in self.tensors.items()}
        write_atomically(path, lambda tmp: save_file(tensors, tmp, metadata=header))

    @classmethod
    def load(cls, path: str | Path, backbone_hash: str | None = None) -> "Adapter":
        """Load and check; with `backbone_hash`, refuse an adapter trained on another backbone."""
        metadata = read_metadata(path)
        if backbone_hash is not None and metadata.get("backbone_hash") != backbone_hash:
            raise AdapterMismatchError(
                f"adapter {Path(path).name} was trained on backbone {metadata.get('backbone_hash')!r}, "
                f"but the server runs {backbone_hash!r}"
            )
        return cls(tensors=load_file(str(path)), metadata=metadata)


def read_metadata(path: str | Path) -> dict[str, Any]:
    try:
        with safe_open(str(path), framework="pt") as f:
            header = f.metadata() or {}
    except (SafetensorError, OSError) as e:
        raise InvalidDataError(f"{Path(path).name} is not a readable safetensors file: {e}") from None
    if METADATA_KEY not in header:
        raise InvalidDataError(f"{Path(path).name} has no {METADATA_KEY!r} metadata: not an adapter")
    try:
        metadata = json.loads(header[METADATA_KEY])
    except json.JSONDecodeError as e:
        raise InvalidDataError(f"{Path(path).name} has corrupt adapter metadata: {e}") from None
    if not isinstance(metadata, dict) or metadata.pop("format", None) != FORMAT:
        raise InvalidDataError(f"{Path(path).name} is not in format {FORMAT}")
    return metadata
