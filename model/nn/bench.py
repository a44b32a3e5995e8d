"""CPU throughput of meta-training steps and latency of serving steps.

``python -m metacontroller.model.nn.bench`` prints episodes/s (forward + backward + AdamW step) for a few
sizes, in fp32 and under bf16 autocast, and the per-step latency of ``StepPolicy``.
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace

import torch

from .batch import TokenLayout
from .config import ModelConfig
from .inference import StepPolicy, prepare
from .model import MetaController
from .synthetic import random_batch

log = logging.getLogger(__name__)


def throughput(config: ModelConfig, batch_size: int = 16, S: int = 4, Q: int = 4, J: int = 10,
               steps: int = 4, warmup: int = 1, bf16: bool = False) -> float:
    """Training episodes per second (forward + backward + clip + fused AdamW) at the fastest of ``steps``.

    The fastest step, not the mean: the CPU is shared, and the least disturbed step is the reproducible one.
    """
    torch.manual_seed(0)
    model = MetaController(replace(config, n_embodiment_slots=4, n_task_slots=8)).train()
    # fused=True: one kernel for all parameters; the per-tensor CPU AdamW cost as much as a backward pass.
    optimizer = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=0.0, fused=True)
    batch = random_batch(model.config, batch_size, S, Q, J)
    best = float("inf")
    for i in range(warmup + steps):
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss, _ = model(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        optimizer.step()
        if i >= warmup:
            best = min(best, time.perf_counter() - start)
    return batch_size / best


def step_latency(config: ModelConfig, J: int = 16, support_keys: int = 2500, steps: int = 30) -> float:
    """Median seconds per ``StepPolicy.step`` at B=1 with ``support_keys`` demo steps and a full window."""
    torch.manual_seed(0)
    model = MetaController(config).eval()
    T = config.history
    layout = TokenLayout(kind=torch.randint(0, 2, (J,)), actuated=torch.ones(J, dtype=torch.bool),
                         position=torch.arange(J))
    S = support_keys // T
    policy = StepPolicy(model, prepare(model, torch.randn(1, S, T, J, 3), torch.rand(1, S, T, J), layout))
    times = []
    with torch.inference_mode():
        for i in range(T + steps):  # the first T steps fill the window and are not timed
            start = time.perf_counter()
            policy.step(torch.randn(J, 3))
            if i >= T:
                times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2, help="timed training steps per measurement")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch CPU threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    log.info("threads=%d, batch 16 x (4 support + 4 query) x 10 steps x 10 joints", torch.get_num_threads())
    for hidden, blocks in [(128, 2), (128, 3), (256, 3)]:
        config = ModelConfig(hidden=hidden, blocks=blocks)
        for bf16 in (False, True):
            rate = throughput(config, steps=args.steps, bf16=bf16)
            log.info("hidden %d x %d blocks, %s: %.1f episodes/s", hidden, blocks,
                     "bf16 autocast" if bf16 else "fp32", rate)
    torch.set_num_threads(1)  # B=1 serving is latency-bound; one thread avoids OpenMP barrier waits
    latency = step_latency(ModelConfig(hidden=128, blocks=2))
    log.info("StepPolicy.step, hidden 128 x 2 blocks, J=16, 2,500 demo keys, 1 thread: %.2f ms",
             latency * 1e3)

if __name__ == "__main__":
    main()
