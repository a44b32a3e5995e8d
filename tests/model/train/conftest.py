import pytest

from metacontroller.model.nn.config import ModelConfig
from metacontroller.model.weights import Backbone


@pytest.fixture(scope="session")
def tiny_backbone() -> Backbone:
    config = ModelConfig(hidden=32, heads=2, blocks=1, lora_rank=4, dropout=0.0, drop_path=0.0,
                         n_embodiment_slots=2, n_task_slots=2)  # fmt: skip
    return Backbone.random(config)
