"""Episodic support/query sampling: tokenized demonstrations -> EpisodeBatch.

One `TokenizedTask` holds the normalized token features and token actions of one (embodiment, task)'s
trajectories. An episode draws S support windows and Q query windows of `history` steps from two disjoint
sets of its trajectories, so the query is predicted from other demonstrations than its own. Small
embodiments are packed along the joint axis: a row of `pack_tokens` tokens holds several independent
episodes of the same (embodiment, task), told apart by `group` (f_s attends only within a group).

Sampling needs only numpy and torch (a GPU machine without MuJoCo can meta-train from saved tokens);
only `tokenize` needs the embodiment's model, so it imports it when called.
"""

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch

from metacontroller.model.errors import InvalidDataError, InvalidInputError
from metacontroller.model.nn.batch import PAD, EpisodeBatch

if TYPE_CHECKING:
    from metacontroller.model.embodiment import EmbodimentSpec, Normalizer

MIN_DEMO_STEPS = 10
"""A demonstration must fill at least one history window."""


class Demo(Protocol):
    """What sampling needs of a trajectory (the dataset format's Trajectory satisfies it)."""

    qpos: np.ndarray
    qvel: np.ndarray
    extras: np.ndarray
    action: np.ndarray


@dataclass(frozen=True)
class TokenizedTask:
    """Normalized tokens of one (embodiment, task)'s trajectories, ready for window sampling."""

    kind_ids: np.ndarray
    """(J,) token kinds of the embodiment (EmbodimentSpec.kind_ids)."""
    actuated: np.ndarray
    """(J,) bool: the token receives an action."""
    states: list[np.ndarray]
    """Per trajectory (T_i, J, 3) float32 normalized features."""
    actions: list[np.ndarray]
    """Per trajectory (T_i, J) float32 token actions in [-1, 1]."""
    normalizer: dict[str, Any]
    """The normalization the states went through (`Normalizer.to_dict()`)."""
    stages: tuple[int, ...] = ()
    """Per trajectory expert stage id (quality level); adjacent stages are sampled together."""

    @property
    def num_tokens(self) -> int:
        return len(self.kind_ids)


def tokenize(
    spec: "EmbodimentSpec",
    demos: Sequence[Demo],
    normalizer: "Normalizer | None" = None,
    stages: Sequence[int] = (),
) -> TokenizedTask:
    """Tokenize demos; fit the normalizer on them unless one is given."""
    from metacontroller.model.embodiment import ActionCodec, Normalizer, StateTokenizer

    if not demos:
        raise InvalidDataError("at least one demonstration is required")
    for i, d in enumerate(demos):
        if len(d.qpos) < MIN_DEMO_STEPS:
            steps = len(d.qpos)
            raise InvalidDataError(f"trajectory {i} has {steps} steps; at least {MIN_DEMO_STEPS} needed")
    tokenizer, codec = StateTokenizer(spec), ActionCodec(spec)
    features = [tokenizer(d.qpos, d.qvel, d.extras) for d in demos]
    normalizer = normalizer or Normalizer.fit(spec, np.concatenate(features))
    states = [normalizer(f).astype(np.float32) for f in features]
    actions = [codec.encode(d.action).astype(np.float32) for d in demos]
    return TokenizedTask(
        spec.kind_ids, spec.actuated_mask, states, actions, normalizer.to_dict(), tuple(stages)
    )


def split_support_query(count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Disjoint support / query trajectory indices (with one trajectory, both are that trajectory)."""
    if count == 1:
        return np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
    order = rng.permutation(count)
    half = count // 2
    return order[half:], order[:half]


@dataclass(frozen=True)
class EpisodeShape:
    support: int = 4
    """S: support windows per episode."""
    query: int = 4
    """Q: query windows per episode."""
    history: int = 10
    """T: steps per window."""
    pack_tokens: int = 10
    """J of a packed row: small embodiments are packed up to this many tokens."""


def _windows(
    states: list[np.ndarray], actions: list[np.ndarray], ids: np.ndarray, count: int, T: int, rng
) -> tuple[np.ndarray, np.ndarray]:
    out_s = np.zeros((count, T) + states[0].shape[1:], dtype=np.float32)
    out_a = np.zeros((count, T, actions[0].shape[1]), dtype=np.float32)
    for n, i in enumerate(rng.choice(ids, size=count)):
        start = rng.integers(0, max(1, len(states[i]) - T + 1))
        window = slice(start, start + T)
        length = len(states[i][window])
        out_s[n, :length], out_a[n, :length] = states[i][window], actions[i][window]
    return out_s, out_a


def sample_episodes(
    tasks: Sequence[TokenizedTask],
    embodiment_slots: Sequence[int],
    task_slots: Sequence[int],
    shape: EpisodeShape,
    rng: np.random.Generator,
    stage_window: int = 10,
) -> EpisodeBatch:
    """One row per entry of `tasks` (repeats allowed). Each row packs floor(pack_tokens / J) episodes.

    With stage ids, each episode first picks a window of `stage_window` adjacent stages, so support and
    query come from experts of similar quality (the paper's temporal segments).
    """
    S, Q, T = shape.support, shape.query, shape.history
    J_row = max(shape.pack_tokens, max(t.num_tokens for t in tasks))
    B = len(tasks)
    kind = np.full((B, J_row), PAD, dtype=np.int64)
    group = np.full((B, J_row), -1, dtype=np.int64)
    position = np.zeros((B, J_row), dtype=np.int64)
    actuated = np.zeros((B, J_row), dtype=bool)
    s_states = np.zeros((B, S, T, J_row, 3), dtype=np.float32)
    s_actions = np.zeros((B, S, T, J_row), dtype=np.float32)
    q_states = np.zeros((B, Q, T, J_row, 3), dtype=np.float32)
    q_actions = np.zeros((B, Q, T, J_row), dtype=np.float32)
    for b, task in enumerate(tasks):
        J = task.num_tokens
        for instance in range(J_row // J):
            cols = slice(instance * J, (instance + 1) * J)
            kind[b, cols] = task.kind_ids
            group[b, cols] = instance
            position[b, cols] = np.arange(J)
            actuated[b, cols] = task.actuated
            pool = np.arange(len(task.states))
            if task.stages:
                stages = np.asarray(task.stages)
                low = rng.choice(stages) - stage_window // 2
                near = pool[(stages >= low) & (stages < low + stage_window)]
                pool = near if len(near) else pool
            support, query = split_support_query(len(pool), rng)
            s_states[b, :, :, cols], s_actions[b, :, :, cols] = _windows(
                task.states, task.actions, pool[support], S, T, rng
            )
            q_states[b, :, :, cols], q_actions[b, :, :, cols] = _windows(
                task.states, task.actions, pool[query], Q, T, rng
            )
    return EpisodeBatch(
        kind=torch.from_numpy(kind),
        actuated=torch.from_numpy(actuated),
        group=torch.from_numpy(group),
        position=torch.from_numpy(position),
        embodiment=torch.tensor(list(embodiment_slots), dtype=torch.long),
        task=torch.tensor(list(task_slots), dtype=torch.long),
        support_states=torch.from_numpy(s_states),
        support_actions=torch.from_numpy(s_actions),
        support_valid=torch.ones(B, S, T, dtype=torch.bool),
        query_states=torch.from_numpy(q_states),
        query_actions=torch.from_numpy(q_actions),
        query_valid=torch.ones(B, Q, T, dtype=torch.bool),
    )


def negate_actions(batch: EpisodeBatch, probability: float, rng: np.random.Generator) -> EpisodeBatch:
    """Negate each token's actions, in the support and the query of its row alike, with `probability`.

    A negated token's query actions then follow from its support actions only, not from the states: a
    meta-training augmentation that keeps the task slots from memorizing each task's state -> action map
    and leaving the matching unused. With probability 0 the batch and `rng` are left as they are.
    """
    if probability <= 0.0:
        return batch
    flip = torch.from_numpy(rng.random(tuple(batch.kind.shape)) < probability)  # (B, J)
    signs = 1.0 - 2.0 * flip.to(batch.support_actions.dtype)[:, None, None, :]
    return dataclasses.replace(batch, support_actions=batch.support_actions * signs,
                               query_actions=batch.query_actions * signs)  # fmt: skip


MAX_STATE_NOISE = 10.0
"""Normalized features have std ~1: noise beyond this is a typo, not a setting."""


def check_state_noise(std: float) -> None:
    """Raise InvalidInputError unless `std` is a usable `perturb_states` level."""
    if not 0.0 <= std <= MAX_STATE_NOISE:
        raise InvalidInputError(f"state_noise must be in [0, {MAX_STATE_NOISE:g}], got {std!r}")


def perturb_states(batch: EpisodeBatch, std: float, rng: np.random.Generator,
                   support: bool = False) -> EpisodeBatch:
    """Add Gaussian noise of `std` (in normalized feature units) to the query states, and with `support` to
    the support states too (the baselines regress every window); the target actions stay the expert's.

    The policy then learns to act from states near, not only on, the demonstrated ones: closed-loop, its own
    small errors lead it there. Features that are exactly 0 (a token's absent feature, padding) stay 0. With
    std 0 the batch and `rng` are left as they are.
    """
    if std <= 0.0:
        return batch

    def noisy(states: torch.Tensor) -> torch.Tensor:
        noise = torch.from_numpy(rng.standard_normal(tuple(states.shape)).astype(np.float32) * std)
        return torch.where(states != 0, states + noise, states)

    support_states = noisy(batch.support_states) if support else batch.support_states
    return dataclasses.replace(batch, support_states=support_states, query_states=noisy(batch.query_states))
