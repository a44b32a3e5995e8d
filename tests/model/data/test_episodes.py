"""Episode sampling on synthetic tokens: support/query disjointness, row shapes, action negation, state
noise."""

import numpy as np
import torch

from metacontroller.model.data.episodes import (
    EpisodeShape,
    TokenizedTask,
    negate_actions,
    perturb_states,
    sample_episodes,
)


def coded_task(trajectories: int = 5, steps: int = 40, tokens: int = 3) -> TokenizedTask:
    """Every action of trajectory i is (i + 1) / 10, so a window tells which trajectory it came from."""
    actions = [np.full((steps, tokens), (i + 1) / 10, dtype=np.float32) for i in range(trajectories)]
    rng = np.random.default_rng(0)
    states = [rng.normal(size=(steps, tokens, 3)).astype(np.float32) for _ in range(trajectories)]
    return TokenizedTask(np.ones(tokens, dtype=np.int64), np.ones(tokens, dtype=bool), states, actions, {})


def trajectory_ids(actions: torch.Tensor) -> set[int]:
    return {round(float(a) * 10) - 1 for a in actions.flatten()}


def test_a_fine_tuning_row_matches_many_query_windows_to_support_from_other_demos():
    task = coded_task()
    shape = EpisodeShape(support=4, query=32, history=10, pack_tokens=task.num_tokens)
    for seed in range(5):
        batch = sample_episodes([task], [0], [0], shape, np.random.default_rng(seed))
        assert batch.support_actions.shape == (1, 4, 10, 3) and batch.query_actions.shape == (1, 32, 10, 3)
        assert trajectory_ids(batch.support_actions).isdisjoint(trajectory_ids(batch.query_actions))


def test_negate_actions_flips_a_token_in_support_and_query_alike():
    task = coded_task()
    batch = sample_episodes([task] * 64, [0] * 64, [0] * 64, EpisodeShape(), np.random.default_rng(0))
    assert negate_actions(batch, 0.0, np.random.default_rng(1)) is batch
    flipped = negate_actions(batch, 1.0, np.random.default_rng(1))
    assert torch.equal(flipped.support_actions, -batch.support_actions)
    assert torch.equal(flipped.query_actions, -batch.query_actions)

    half = negate_actions(batch, 0.5, np.random.default_rng(1))
    support_sign = torch.sign(half.support_actions * batch.support_actions)[:, 0, 0]  # (B, J)
    query_sign = torch.sign(half.query_actions * batch.query_actions)[:, 0, 0]
    real = batch.kind != -1
    assert torch.equal(support_sign[real], query_sign[real])
    assert (half.support_actions * support_sign[:, None, None, :] == batch.support_actions).all()
    assert 0.35 < (support_sign[real] < 0).float().mean() < 0.65
    assert torch.equal(half.support_states, batch.support_states)


def test_state_noise_moves_only_the_states_that_are_present():
    task = coded_task()
    batch = sample_episodes([task] * 64, [0] * 64, [0] * 64, EpisodeShape(), np.random.default_rng(0))
    assert perturb_states(batch, 0.0, np.random.default_rng(1)) is batch
    for support in (False, True):
        noisy = perturb_states(batch, 0.1, np.random.default_rng(1), support=support)
        moved = ("query_states", "support_states") if support else ("query_states",)
        for name in ("support_states", "support_actions", "query_states", "query_actions"):
            before, after = getattr(batch, name), getattr(noisy, name)
            if name not in moved:
                assert torch.equal(after, before)
                continue
            present = before != 0  # packing pads the 10-token rows past 3 x 3 tokens with zeros
            assert not present.all() and present.any()
            change = after - before
            assert (change[~present] == 0).all() and 0.09 < float(change[present].std()) < 0.11
