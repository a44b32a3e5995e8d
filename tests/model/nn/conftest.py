"""Tiny models and batches for the network tests (hidden 32, 1 block: the whole folder runs in seconds)."""

from __future__ import annotations

import pytest
import torch

from metacontroller.model.nn.adapters import adaptive_parameters
from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.nn.model import MetaController
from metacontroller.model.nn.synthetic import random_batch


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny models gain nothing from a second intra-op thread; on a loaded host its spin-waits made single
    tests 60x slower (0.2 s -> 12 s). Restored afterwards for the rest of the session."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def config() -> ModelConfig:
    return ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, history=5, max_tokens=8,
                       n_embodiment_slots=2, n_task_slots=2)


def perturb_slot(model: MetaController, kind: str | None, slot: int, scale: float = 0.2) -> None:
    """Move adaptive tensors of one slot (of ``kind``, or both kinds) away from their initialization."""
    params = dict(model.named_parameters())
    with torch.no_grad():
        for name, k in adaptive_parameters(model).items():
            if kind is None or k == kind:
                params[name][slot].add_(torch.randn_like(params[name][slot]) * scale)


@pytest.fixture
def perturb():
    """The ``perturb_slot`` helper, as a fixture so test modules need not import conftest."""
    return perturb_slot


@pytest.fixture
def model(config: ModelConfig) -> MetaController:
    """Eval-mode model whose slots all differ from a fresh slot (so LoRA and biases matter)."""
    torch.manual_seed(0)
    net = MetaController(config)
    for slot in range(2):
        perturb_slot(net, None, slot)
    return net.eval()


@pytest.fixture
def batch(config: ModelConfig):
    """Four rows: unpacked and packed layouts, mixed slots, some right-padded windows."""
    return random_batch(config, batch_size=4, S=2, Q=2, J=6, seed=1, short_windows=True)
