"""CPU throughput of meta-training steps and latency of serving steps.

``python -m metacontroller.model.nn.bench`` prints episodes/s (forward + backward + AdamW step) for a few
sizes, in fp32 and under bf16 autocast (``--precision``: emulated bf16 on an AVX2-only CPU is ~9x slower),
and the per-step latency of ``StepPolicy``.

``python -m metacontroller.model.nn.bench --serving`` prints, for the CPU-sized model on the token layouts of
reacher_four, hopper and wolf with 2,500 demo keys per joint, single-threaded, the wall-clock p50/p99 and
the CPU time (``time.thread_time``) p50/p99 of one control step for ``StepPolicy`` (the exact reference
path) and for ``FastStepPolicy`` in fp32 and in bf16. The variants run interleaved step by step, so
background load on the machine hits all of them alike; wall time includes waiting for a core, CPU time
does not.

``python -m metacontroller.model.nn.bench --train-precision`` trains the CPU-sized model for 50 steps on
synthetic batches in fp32 and under bf16 autocast from the same seed and batches, both for meta-training
(every parameter) and for fine-tuning (adapter slots only, the rest frozen), and prints both loss
trajectories and the seconds per step.
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace

import torch

from .adapters import freeze_shared, model_for_new_slot
from .batch import GLOBAL, HINGE, SLIDE, TokenLayout
from .config import ModelConfig
from .inference import StepPolicy, prepare
from .model import MetaController
from .serving import FastStepPolicy, ServingModel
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
            loss = model(batch)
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


def loss_trajectory(config: ModelConfig, bf16: bool, finetune: bool, steps: int = 50,
                    batch_size: int = 8) -> tuple[list[float], float]:
    """Losses of ``steps`` fused-AdamW steps on fixed synthetic batches, and the median seconds per step.

    ``finetune``: a one-slot model with only the adapter tensors trainable, as ``train.finetune`` does.
    """
    torch.manual_seed(0)
    model = MetaController(replace(config, n_embodiment_slots=2, n_task_slots=2))
    lr = 2e-4
    if finetune:
        model, lr = model_for_new_slot(model, embodiment=0, task=0), 1e-3
    params = freeze_shared(model) if finetune else list(model.parameters())
    optimizer = torch.optim.AdamW(params, lr=lr, weight_decay=0.0, fused=True)
    model.train()
    batches = [random_batch(model.config, batch_size, S=4, Q=4, J=10, seed=i) for i in range(4)]
    losses, seconds = [], []
    for step in range(steps):
        torch.manual_seed(step)  # the same dropout draws in both precisions
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = model(batches[step % len(batches)])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 5.0)
        optimizer.step()
        seconds.append(time.perf_counter() - start)
        losses.append(loss.item())
    return losses, sorted(seconds)[len(seconds) // 2]


def precision_report(steps: int = 50) -> None:
    """Log fp32 vs bf16-autocast loss trajectories for meta-training and fine-tuning."""
    config = ModelConfig.small()
    for finetune in (False, True):
        fp32, fp32_s = loss_trajectory(config, bf16=False, finetune=finetune, steps=steps)
        bf16, bf16_s = loss_trajectory(config, bf16=True, finetune=finetune, steps=steps)
        name = "fine-tuning" if finetune else "meta-training"
        gap = max(abs(a - b) / a for a, b in zip(fp32, bf16, strict=True))
        log.info("%s: %.1f ms/step fp32, %.1f ms/step bf16; largest relative loss gap %.3f", name,
                 fp32_s * 1e3, bf16_s * 1e3, gap)
        for step in range(0, steps, 10):
            window = slice(step, step + 10)
            log.info("  steps %2d-%2d mean loss fp32 %.4f bf16 %.4f", step + 1, step + 10,
                     sum(fp32[window]) / 10, sum(bf16[window]) / 10)


def _percentiles(samples: list[float]) -> tuple[float, float]:
    """(p50, p99) in milliseconds."""
    ordered = sorted(samples)
    return ordered[len(ordered) // 2] * 1e3, ordered[min(len(ordered) - 1, int(len(ordered) * 0.99))] * 1e3


SERVING_LAYOUTS = {
    # (token kinds, actuated tokens) of three held-out robots, as their MJCF files tokenize.
    "reacher_four": ([HINGE] * 4 + [GLOBAL], range(4)),
    "hopper": ([SLIDE, SLIDE] + [HINGE] * 5 + [GLOBAL], range(3, 7)),
    "wolf": ([SLIDE, SLIDE] + [HINGE] * 13, range(3, 15)),
}


def serving_latency(config: ModelConfig, robot: str, support_keys: int = 2500,
                    steps: int = 200) -> dict[str, dict[str, tuple[float, float]]]:
    """Per-step latency of the serving paths, interleaved: name -> {"wall": (p50, p99), "cpu": (p50, p99)}.

    ``robot`` names a layout of ``SERVING_LAYOUTS``. Each path runs ``steps`` timed steps after a full
    window of untimed ones (the steady, sliding state).
    """
    torch.manual_seed(0)
    model = MetaController(config).eval()
    T = config.history
    kinds, actuated_tokens = SERVING_LAYOUTS[robot]
    J = len(kinds)
    actuated = torch.zeros(J, dtype=torch.bool)
    actuated[list(actuated_tokens)] = True
    layout = TokenLayout(kind=torch.tensor(kinds), actuated=actuated, position=torch.arange(J))
    S = support_keys // T
    cache = prepare(model, torch.randn(1, S, T, J, 3), torch.rand(1, S, T, J) * 2 - 1, layout)
    policies: dict[str, StepPolicy | FastStepPolicy] = {
        "StepPolicy (reference)": StepPolicy(model, cache),
        "FastStepPolicy fp32": FastStepPolicy(ServingModel.build(model, cache)),
        "FastStepPolicy bf16": FastStepPolicy(ServingModel.build(model, cache, torch.bfloat16)),
    }
    wall: dict[str, list[float]] = {name: [] for name in policies}
    cpu: dict[str, list[float]] = {name: [] for name in policies}
    with torch.inference_mode():
        for i in range(T + steps):
            state = torch.randn(J, 3)
            for name, policy in policies.items():
                start, start_cpu = time.perf_counter(), time.thread_time()
                policy.step(state)
                if i >= T:
                    cpu[name].append(time.thread_time() - start_cpu)
                    wall[name].append(time.perf_counter() - start)
    return {name: {"wall": _percentiles(wall[name]), "cpu": _percentiles(cpu[name])} for name in policies}


def serving_report(steps: int) -> None:
    """Log ``serving_latency`` for the CPU-sized model on each of ``SERVING_LAYOUTS``, one thread."""
    torch.set_num_threads(1)
    config = ModelConfig.small()
    for robot in SERVING_LAYOUTS:
        for name, times in serving_latency(config, robot, steps=steps).items():
            log.info("%-12s %-22s wall p50 %6.2f p99 %6.2f ms | cpu p50 %6.2f p99 %6.2f ms", robot, name,
                     *times["wall"], *times["cpu"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2, help="timed training steps per measurement")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch CPU threads")
    parser.add_argument("--serving", action="store_true", help="only the serving step latencies")
    parser.add_argument("--serving-steps", type=int, default=200, help="timed control steps per path")
    parser.add_argument("--train-precision", action="store_true", help="only fp32 vs bf16 loss trajectories")
    parser.add_argument("--precision", choices=("fp32", "bf16", "both"), default="both",
                        help="training throughput in fp32, under bf16 autocast, or both")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.serving:
        serving_report(args.serving_steps)
        return
    if args.train_precision:
        torch.set_num_threads(args.threads)
        precision_report()
        return
    torch.set_num_threads(args.threads)
    log.info("threads=%d, batch 16 x (4 support + 4 query) x 10 steps x 10 joints", torch.get_num_threads())
    for hidden, blocks in [(128, 2), (128, 3), (256, 3)]:
        config = ModelConfig(hidden=hidden, blocks=blocks)
        for bf16 in {"fp32": (False,), "bf16": (True,), "both": (False, True)}[args.precision]:
            rate = throughput(config, steps=args.steps, bf16=bf16)
            log.info("hidden %d x %d blocks, %s: %.1f episodes/s", hidden, blocks,
                     "bf16 autocast" if bf16 else "fp32", rate)
    torch.set_num_threads(1)  # B=1 serving is latency-bound; one thread avoids OpenMP barrier waits
    latency = step_latency(ModelConfig(hidden=128, blocks=2))
    log.info("StepPolicy.step, hidden 128 x 2 blocks, J=16, 2,500 demo keys, 1 thread: %.2f ms",
             latency * 1e3)

if __name__ == "__main__":
    main()
