"""What the baselines share at evaluation: a token-space controller behind the rollout interface. Their
objective is `metacontroller.model.nn.bc`, their trainer `metacontroller.model.train.loop.fit` (the one
our fine-tuning uses)."""

from abc import ABC, abstractmethod

import numpy as np
import torch

from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer


class TokenController(ABC):
    """The rollout interface (reset / act in actuator space) around a predictor of per-token actions;
    `reset` is for subclasses with a state history."""

    def __init__(self, spec: EmbodimentSpec, normalizer: Normalizer) -> None:
        self.spec = spec
        self.normalizer = normalizer
        self.tokenizer = StateTokenizer(spec)
        self.codec = ActionCodec(spec)

    def reset(self) -> None:  # noqa: B027  (a Markovian controller has nothing to reset)
        """New episode."""

    @abstractmethod
    def predict(self, state: torch.Tensor) -> torch.Tensor:
        """Normalized token features (J, 3) of this step -> per-token actions (J,)."""

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        """One control step: state -> actuator controls (nu,), clipped to ctrlrange."""
        features = self.normalizer(self.tokenizer(qpos, qvel, extras)[0])
        with torch.inference_mode():
            tokens = self.predict(torch.from_numpy(features.astype(np.float32))).numpy().astype(np.float64)
        tokens[~self.spec.actuated_mask] = 0.0
        return self.codec.decode(tokens)
