"""Meta-train the backbone on the training tasks' datasets (resumes from RUN_DIR/checkpoint.pt).

Multi-process: `torchrun --nproc-per-node N $(which metacontroller) train ...` (gloo on CPU, nccl on CUDA).
"""

import logging

from metacontroller.model.train.meta import TrainConfig

Args = TrainConfig


def run(args: TrainConfig) -> int:
    from metacontroller.model.train.meta import train

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    backbone = train(args)
    print(f"backbone {backbone.hash}: {len(backbone.tasks)} tasks, {len(backbone.embodiments)} embodiments")
    return 0
