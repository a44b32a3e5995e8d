"""MetaMorph-style baseline: few-shot adaptation of the meta-trained model (network in
`metacontroller.model.nn.metamorph`, meta-training in `metacontroller.model.train.metamorph`).

Adaptation fine-tunes on the k demonstrations, either every parameter (`full`) or only the parts outside
the transformer (`head`: token projections, embeddings and the action head).
"""

import copy
from collections.abc import Callable, Sequence
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from metacontroller.model.data.episodes import Demo, EpisodeShape, perturb_states, sample_episodes, tokenize
from metacontroller.model.embodiment import EmbodimentSpec, Normalizer
from metacontroller.model.eval.baselines.common import TokenController
from metacontroller.model.nn.batch import EpisodeBatch
from metacontroller.model.nn.metamorph import MetaMorph
from metacontroller.model.train.loop import FitConfig, fit
from metacontroller.model.train.metamorph import MetaMorphCheckpoint

FinetuneMode = Literal["full", "head"]


class MetaMorphController(TokenController):
    def __init__(self, model: MetaMorph, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        super().__init__(spec, normalizer)
        self.model = model
        J = spec.num_tokens
        # kind, actuated, position, group of one unpacked instance: (1, J) each.
        self.layout = (torch.from_numpy(spec.kind_ids).view(1, J),
                       torch.from_numpy(spec.actuated_mask).view(1, J),
                       torch.arange(J).view(1, J), torch.zeros(1, J, dtype=torch.long))  # fmt: skip

    def predict(self, states: torch.Tensor) -> torch.Tensor:
        K = states.shape[0]
        return self.model(states[:, None], *(x.expand(K, -1) for x in self.layout))[:, 0]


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
    state_noise: float = 0.0,
) -> tuple[MetaMorphController, dict[str, Any]]:
    """Fine-tune a copy of the meta-trained model on `demos` with our fine-tuning's sampler and batch.

    A seen embodiment keeps its meta-training normalizer (the one the model learned with); an unseen one
    gets one fitted on the demos, as our fine-tuning does. `state_noise`: `perturb_states` on every window.
    """
    seen = checkpoint.normalizers.get(spec.name)
    normalizer = Normalizer.from_dict(seen) if seen else None
    data = tokenize(spec, demos, normalizer)
    torch.manual_seed(fit_config.seed)
    model = copy.deepcopy(checkpoint.model)
    trainable = set(map(id, head_parameters(model))) if mode == "head" else None
    for p in model.parameters():
        p.requires_grad_(trainable is None or id(p) in trainable)
    shape, B = EpisodeShape(), fit_config.batch_size

    def sample(rng: np.random.Generator) -> EpisodeBatch:
        batch = sample_episodes([data] * B, [0] * B, [0] * B, shape, rng)
        return perturb_states(batch, state_noise, rng, support=True)

    controller = MetaMorphController(model, spec, normalizer or Normalizer.from_dict(data.normalizer))
    metrics = fit(model, model.parameters(), sample, model.loss, fit_config,
                  select=(lambda: select(controller)) if select else None, on_event=on_event)  # fmt: skip
    metrics["mode"] = mode
    return controller, metrics
