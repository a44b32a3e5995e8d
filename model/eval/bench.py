"""Wall time of closed-loop rollouts, one episode at a time against every episode in lockstep.

``python -m metacontroller.model.eval.bench --task hopper-hop`` runs the 10 selection episodes of the task
both ways for each method and prints the seconds and the mean return: ours from the 5-shot seed-0 adapter
of the task in `results/table1-5shot/ours/` (only hopper hop's is committed; without one ours is left out),
FS-DT and MetaMorph after one training step (a rollout costs the same whatever the weights have learned).
One at a time is a rollout per seed, as every method ran before lockstep rollouts.
"""

import argparse
import logging
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from metacontroller.model.data.splits import load_splits
from metacontroller.model.eval.baselines import FSDTConfig, finetune_metamorph, train_fsdt
from metacontroller.model.eval.fewshot import demo_ids, demonstrations, task_runtime
from metacontroller.model.eval.rollout import LockstepController, rollout
from metacontroller.model.suite import TASKS, embodiment_spec
from metacontroller.model.train.adapter import Adapter
from metacontroller.model.train.loop import FitConfig
from metacontroller.model.train.metamorph import MetaMorphCheckpoint
from metacontroller.model.weights import load_backbone

ROOT = Path(__file__).resolve().parents[2]
log = logging.getLogger(__name__)


def controllers(task: str) -> Iterator[tuple[str, LockstepController]]:
    demos = demonstrations(task, demo_ids(5))
    adapter_path = ROOT / "results" / "table1-5shot" / "ours" / f"{task}-0.safetensors"
    if adapter_path.exists():
        backbone = load_backbone("shipped")
        adapter = Adapter.load(adapter_path, backbone_hash=backbone.hash)
        yield "ours", task_runtime(backbone, adapter, task, demos).new_group()
    spec, one_step = embodiment_spec(TASKS[task].embodiment), FitConfig(steps=1, batch_size=1)
    fsdt, _ = train_fsdt(spec, demos, FSDTConfig(), one_step)
    yield "FS-DT", fsdt
    checkpoint = MetaMorphCheckpoint.load(ROOT / "model" / "weights" / "metamorph")
    metamorph, _ = finetune_metamorph(checkpoint, spec, demos, one_step)
    yield "MetaMorph", metamorph


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--task", default="hopper-hop", choices=sorted(TASKS))
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # absl configured logging first
    torch.set_num_threads(args.threads)
    seeds = load_splits().selection_seeds
    for method, controller in controllers(args.task):
        for label, groups in (("one at a time", [[seed] for seed in seeds]), ("lockstep", [seeds])):
            start = time.perf_counter()
            returns = [r for group in groups for r in rollout(args.task, controller, group).returns]
            log.info("%s %s %s: %.1f s for %d episodes, mean return %.2f", args.task, method, label,
                     time.perf_counter() - start, len(returns), np.mean(returns))


if __name__ == "__main__":
    main()
