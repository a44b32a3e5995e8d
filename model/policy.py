"""Serving runtime: backbone + adapter + demonstrations -> a closed-loop controller in actuator space.

`AdapterRuntime` is built once per adapter: it assembles the one-slot model, encodes all demonstrations
into sigma's keys and values (the demo features never change) and folds both into the dense serving fast
path (`ServingModel`). Each control session then gets a cheap `Policy` with its own state history.

Threads: every thread that calls `Policy.act` runs torch with one intra-op thread (`SERVING_THREADS`). One
step is a B=1 latency problem; a second OpenMP thread buys nothing there and, on a loaded 2-core host,
its barrier spin-waits made a step take ~1 s. torch has no per-thread setting, so this also lowers the
process default for threads started later (e.g. fine-tuning jobs in the server process); on a 2-core
serving host that is wanted too, since a multi-threaded job would fight the sessions for the cores.

Precision: fp32 by default (equals the reference path to ~1e-7). `METACONTROLLER_SERVING_BF16=1` (or
`AdapterRuntime(dtype=torch.bfloat16)`) runs the whole step in bf16: about as fast for one session and
~1.5x faster for 8-16 sessions stepped together on this CPU, but actions then differ from fp32 by up to
~1e-2 (more with a sharper sigma attention or a larger head gain), so it is opt-in. Numbers: `python -m
metacontroller.model.nn.bench --serving`.
"""

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from metacontroller.model.data.episodes import Demo, tokenize
from metacontroller.model.embodiment import ActionCodec, EmbodimentSpec, Normalizer, StateTokenizer
from metacontroller.model.errors import AdapterMismatchError
from metacontroller.model.nn.adapters import model_from_adapter
from metacontroller.model.nn.batch import TokenLayout
from metacontroller.model.nn.inference import prepare
from metacontroller.model.nn.serving import FastStepPolicy, ServingModel, step_many
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.weights import Backbone

if TYPE_CHECKING:  # the suite (dm_control, MuJoCo's task models) is for rollouts, not for serving
    from metacontroller.model.suite.environment import Observation

SERVING_THREADS = 1
"""torch intra-op threads of a thread serving control steps (see the module docstring)."""
SERVING_BF16_ENV = "METACONTROLLER_SERVING_BF16"
"""Set to 1 to serve in bf16 when `AdapterRuntime` is not given a `dtype`."""


def default_serving_dtype() -> torch.dtype:
    return torch.bfloat16 if os.environ.get(SERVING_BF16_ENV, "") == "1" else torch.float32


class AdapterRuntime:
    def __init__(self, backbone: Backbone, adapter: Adapter, spec: EmbodimentSpec, demos: Sequence[Demo],
                 dtype: torch.dtype | None = None):
        if adapter.backbone_hash != backbone.hash:
            raise AdapterMismatchError(
                f"adapter was trained on backbone {adapter.backbone_hash!r}, not {backbone.hash!r}"
            )
        if adapter.metadata.get("embodiment_id") != spec.id:
            raise AdapterMismatchError(f"adapter is for embodiment {adapter.metadata.get('embodiment_id')!r}")
        self.spec = spec
        self.normalizer = Normalizer.from_dict(adapter.metadata["normalizer"])
        self.model = model_from_adapter(backbone.model, adapter.tensors, adapter.lora_rank).eval()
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
        self.cache = prepare(self.model, support_states, support_actions, self.layout,
                             temperature=adapter.matching_temperature)
        self.serving = ServingModel.build(self.model, self.cache, dtype or default_serving_dtype(),
                                          action_gain=adapter.action_gain)

    def new_policy(self) -> "Policy":
        return Policy(self)

    def new_group(self) -> "PolicyGroup":
        return PolicyGroup(self)


class Policy:
    """One control session. Not thread-safe: one caller at a time."""

    def __init__(self, runtime: AdapterRuntime) -> None:
        self.runtime = runtime
        self.tokenizer = StateTokenizer(runtime.spec)
        self.codec = ActionCodec(runtime.spec)
        self.steps = FastStepPolicy(runtime.serving)

    def reset(self) -> None:
        self.steps.reset()

    def act(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        """One control step: state -> actuator controls (nu,), clipped to ctrlrange."""
        use_serving_threads()
        return self.decode(self.steps.step(self.observe(qpos, qvel, extras)))

    def observe(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> torch.Tensor:
        """The model's normalized state tokens (J, 3) of one observation (the first half of `act`)."""
        features = self.tokenizer(qpos, qvel, extras)[0]
        return torch.from_numpy(self.runtime.normalizer(features).astype(np.float32))

    def decode(self, tokens: torch.Tensor) -> np.ndarray:
        """Per-token actions (J,) -> actuator controls (nu,), clipped (the last part of `act`)."""
        array = tokens.numpy().astype(np.float64)
        array[~self.runtime.spec.actuated_mask] = 0.0
        return self.codec.decode(array)


class PolicyGroup:
    """Sessions of one runtime stepped together (a `LockstepController`): the rollouts of selection and
    evaluation, one session per initial state, and open-loop errors, one per expert trajectory. Each
    session's actions are its own `Policy.act`'s up to float summation order."""

    def __init__(self, runtime: AdapterRuntime) -> None:
        self.runtime = runtime
        self.policies: list[Policy] = []

    def start(self, episodes: int) -> None:
        self.policies = [Policy(self.runtime) for _ in range(episodes)]

    def act_all(self, observations: Sequence["Observation"]) -> np.ndarray:
        """One observation per session -> actuator controls (sessions, nu)."""
        if len(observations) != len(self.policies):
            raise ValueError(f"{len(observations)} observations for {len(self.policies)} sessions")
        use_serving_threads()
        states = torch.stack([p.observe(o.qpos, o.qvel, o.extras)
                              for p, o in zip(self.policies, observations, strict=True)])  # fmt: skip
        tokens = step_together(self.policies, states)
        return np.stack([p.decode(t) for p, t in zip(self.policies, tokens, strict=True)])


def use_serving_threads() -> None:
    """Call on a thread that steps policies (a pool thread keeps its old count)."""
    if torch.get_num_threads() != SERVING_THREADS:
        torch.set_num_threads(SERVING_THREADS)


def step_together(policies: Sequence[Policy], states: torch.Tensor) -> torch.Tensor:
    """One step of sessions of one `AdapterRuntime` at once: states (K, J, 3) -> per-token actions (K, J);
    row k equals `policies[k]`'s own step (see `step_many`)."""
    return step_many([p.steps for p in policies], states)
