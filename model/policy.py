"""Serving runtime: backbone + adapter + demonstrations -> a closed-loop controller in actuator space.

`AdapterRuntime` is built once per adapter: it assembles the one-slot model and encodes all
demonstrations into sigma's keys and values (the demo features never change). Each control session then
gets a cheap `Policy` with its own state history and its own MjData for forward kinematics.
"""

from collections.abc import Sequence

import numpy as np
import torch

from metacontroller.model.data.episodes import Demo, tokenize
from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer
from metacontroller.model.errors import AdapterMismatchError
from metacontroller.model.nn.adapters import model_from_adapter
from metacontroller.model.nn.batch import TokenLayout
from metacontroller.model.nn.inference import StepPolicy, prepare
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.weights import Backbone


class AdapterRuntime:
    def __init__(self, backbone: Backbone, adapter: Adapter, spec: EmbodimentSpec, demos: Sequence[Demo]):
        if adapter.backbone_hash != backbone.hash:
            raise AdapterMismatchError(
                f"adapter was trained on backbone {adapter.backbone_hash!r}, not {backbone.hash!r}"
            )
        if adapter.metadata.get("embodiment_id") != spec.id:
            raise AdapterMismatchError(f"adapter is for embodiment {adapter.metadata.get('embodiment_id')!r}")
        self.spec = spec
        self.normalizer = Normalizer.from_dict(adapter.metadata["normalizer"])
        self.model = model_from_adapter(backbone.model, adapter.tensors).eval()
        history = backbone.config.history
        data = tokenize(spec, demos, self.normalizer)
        # All demonstrations are the support set: cut each into consecutive history windows.
        windows_s, windows_a = [], []
        for states, actions in zip(data.states, data.actions, strict=True):
            usable = len(states) // history * history
            windows_s.append(states[:usable].reshape(-1, history, *states.shape[1:]))
            windows_a.append(actions[:usable].reshape(-1, history, actions.shape[1]))
        support_states = torch.from_numpy(np.concatenate(windows_s))[None]  # (1, S, T, J, 3)
        support_actions = torch.from_numpy(np.concatenate(windows_a))[None]  # (1, S, T, J)
        self.layout = TokenLayout(
            kind=torch.from_numpy(spec.kind_ids),
            actuated=torch.from_numpy(spec.actuated_mask),
            position=torch.arange(spec.num_tokens),
        )
        self.cache = prepare(self.model, support_states, support_actions, self.layout)

    def new_policy(self) -> "Policy":
        return Policy(self)


class Policy:
    """One control session. Not thread-safe: one caller at a time."""

    def __init__(self, runtime: AdapterRuntime) -> None:
        self.runtime = runtime
        self.tokenizer = StateTokenizer(runtime.spec)
        self.codec = ActionCodec(runtime.spec)
        self.steps = StepPolicy(runtime.model, runtime.cache)

    def reset(self) -> None:
        self.steps.reset()

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        """One control step: state -> actuator controls (nu,), clipped to ctrlrange."""
        spec = self.runtime.spec
        features = self.tokenizer(qpos, qvel, extras)[0]
        state = torch.from_numpy(self.runtime.normalizer(features).astype(np.float32))
        tokens = self.steps.step(state).numpy().astype(np.float64)
        tokens[~spec.actuated_mask] = 0.0
        return self.codec.decode(tokens)
