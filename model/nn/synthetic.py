"""Random episode batches that satisfy the EpisodeBatch contract, for tests and benchmarks."""

from __future__ import annotations

import torch

from .batch import GLOBAL, PAD, EpisodeBatch
from .config import ModelConfig


def random_layout(J: int, instance_tokens: list[int], generator: torch.Generator) -> dict[str, torch.Tensor]:
    """One row's layout: instances of the given token counts packed along J, the rest padding."""
    if sum(instance_tokens) > J:
        raise ValueError(f"instances {instance_tokens!r} do not fit in J={J}")
    kind = torch.full((J,), PAD, dtype=torch.long)
    group = torch.full((J,), -1, dtype=torch.long)
    position = torch.zeros(J, dtype=torch.long)
    actuated = torch.zeros(J, dtype=torch.bool)
    start = 0
    for index, n in enumerate(instance_tokens):
        kind[start:start + n] = torch.randint(0, 2, (n,), generator=generator)
        if n > 2:
            kind[start + n - 1] = GLOBAL  # bigger bodies get an extras token, as hopper does
        group[start:start + n] = index
        position[start:start + n] = torch.arange(n)
        actuated[start:start + n] = torch.rand(n, generator=generator) < 0.7
        actuated[start] = True  # every instance has at least one actuated joint
        start += n
    actuated &= kind != GLOBAL
    return {"kind": kind, "group": group, "position": position, "actuated": actuated}


def random_batch(config: ModelConfig, batch_size: int = 2, S: int = 2, Q: int = 2, J: int = 6,
                 seed: int = 0, pack: bool = True, short_windows: bool = False) -> EpisodeBatch:
    """Random episodes: rows alternate between one instance filling J and (if ``pack``) packed instances.

    ``short_windows`` right-pads some windows, as at the start of an episode.
    """
    gen = torch.Generator().manual_seed(seed)
    T = config.history
    rows = []
    for b in range(batch_size):
        # Odd rows pack two instances plus one padding token.
        sizes = [J // 2, J // 2 - 1] if pack and b % 2 == 1 and J >= 4 else [J]
        rows.append(random_layout(J, sizes, gen))
    layout = {key: torch.stack([row[key] for row in rows]) for key in rows[0]}
    mask = layout["actuated"].float()[:, None, None, :]

    def valid(n: int) -> torch.Tensor:
        lengths = torch.full((batch_size, n), T)
        if short_windows:
            lengths = torch.randint(1, T + 1, (batch_size, n), generator=gen)
        return torch.arange(T) < lengths.unsqueeze(-1)  # (B, n, T) right-padded prefix

    return EpisodeBatch(
        kind=layout["kind"],
        actuated=layout["actuated"],
        group=layout["group"],
        position=layout["position"],
        embodiment=torch.arange(batch_size) % config.n_embodiment_slots,
        task=torch.arange(batch_size) % config.n_task_slots,
        support_states=torch.randn(batch_size, S, T, J, 3, generator=gen),
        support_actions=(torch.rand(batch_size, S, T, J, generator=gen) * 2 - 1) * mask,
        support_valid=valid(S),
        query_states=torch.randn(batch_size, Q, T, J, 3, generator=gen),
        query_actions=(torch.rand(batch_size, Q, T, J, generator=gen) * 2 - 1) * mask,
        query_valid=valid(Q),
    )
