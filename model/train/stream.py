"""The batches a training loop consumes: sampled in the loop, or by worker processes ahead of it.

One core samples ~4,000 meta-training rows a second (a batch of 256 in ~60 ms). On the CPU the training step
is far slower than that, but a GPU's is not, so there (a lent machine has 16 cores) workers sample ahead.
"""

from collections.abc import Callable, Iterator, Sequence

import numpy as np
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from metacontroller.model.nn.batch import EpisodeBatch

Sampler = Callable[[np.random.Generator], EpisodeBatch]


class _Sampled(IterableDataset):
    def __init__(self, sample: Sampler, seed: Sequence[int]) -> None:
        self.sample, self.seed = sample, list(seed)

    def __iter__(self) -> Iterator[EpisodeBatch]:
        worker = get_worker_info()
        rng = np.random.default_rng([*self.seed, worker.id if worker is not None else 0])
        while True:
            yield self.sample(rng)


def batch_stream(sample: Sampler, seed: Sequence[int], workers: int = 0) -> Iterator[EpisodeBatch]:
    """Endless `sample(rng)` batches. Without workers, from one generator seeded with `seed` (what a run
    draws is then the same as calling `sample` in the loop); with workers, each draws from its own generator
    (`seed` + its index) and the batches come in a fixed worker order, so a run is still reproducible."""
    if workers == 0:
        rng = np.random.default_rng(list(seed))
        while True:
            yield sample(rng)
    loader = DataLoader(_Sampled(sample, seed), batch_size=None, num_workers=workers, prefetch_factor=4)
    yield from loader
