"""What the baselines share at evaluation: a token-space controller behind the lockstep rollout interface.
Their objective is `metacontroller.model.nn.bc`, their trainer `metacontroller.model.train.loop.fit` (the
one our fine-tuning uses)."""

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer

if TYPE_CHECKING:
    from metacontroller.model.suite.environment import Observation


class TokenController(ABC):
    """A `LockstepController` (start / act_all in actuator space) around a predictor of per-token actions
    for a batch of episodes, one row each; `start` is for subclasses with a state history."""

    def __init__(self, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        self.spec = spec
        self.normalizer = normalizer
        self.tokenizer = StateTokenizer(spec)
        self.codec = ActionCodec(spec)

    def start(self, episodes: int) -> None:  # noqa: B027  (a Markovian controller keeps no history)
        """New episodes, one row of every later `predict` each."""

    @abstractmethod
    def predict(self, states: torch.Tensor) -> torch.Tensor:
        """Normalized token features (K, J, 3) of this step, one row per episode -> actions (K, J)."""

    def act_all(self, observations: Sequence["Observation"]) -> np.ndarray:
        """One control step of every episode: states -> actuator controls (K, nu), clipped to ctrlrange."""
        features = self.normalizer(self.tokenizer(np.stack([o.qpos for o in observations]),
                                                  np.stack([o.qvel for o in observations]),
                                                  np.stack([o.extras for o in observations])))  # fmt: skip
        with torch.inference_mode():
            tokens = self.predict(torch.from_numpy(features.astype(np.float32))).numpy().astype(np.float64)
        tokens[:, ~self.spec.actuated_mask] = 0.0
        return self.codec.decode(tokens)
