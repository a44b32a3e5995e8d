import itertools

import numpy as np
import torch

from metacontroller.model.train.stream import batch_stream


def draw(rng: np.random.Generator) -> torch.Tensor:
    return torch.from_numpy(rng.random(3))


def first(stream, n: int = 6) -> list[torch.Tensor]:
    batches = list(itertools.islice(stream, n))
    stream.close()
    return batches


def test_without_workers_the_stream_draws_what_the_loop_would():
    rng = np.random.default_rng([7, 0])
    expected = [draw(rng) for _ in range(6)]
    assert all(torch.equal(a, b) for a, b in zip(first(batch_stream(draw, [7, 0])), expected, strict=True))


def test_workers_draw_different_batches_in_a_reproducible_order():
    once, again = first(batch_stream(draw, [7, 0], workers=2)), first(batch_stream(draw, [7, 0], workers=2))
    assert all(torch.equal(a, b) for a, b in zip(once, again, strict=True))
    assert len({tuple(b.tolist()) for b in once}) == 6  # no two workers repeat each other
