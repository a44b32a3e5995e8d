"""Meta-train the backbone on the training tasks' datasets (resumes from RUN_DIR/checkpoint.pt).

Multi-process: `torchrun --nproc-per-node N $(which metacontroller) train ...` (gloo on CPU, nccl on CUDA).
"""

import logging
import os

from metacontroller.model.train.meta import TrainConfig

Args = TrainConfig


def run(args: TrainConfig) -> int:
    from metacontroller.model.data.catalog import Catalog
    from metacontroller.model.train.meta import train
    from metacontroller.model.train.plots import plot_loss

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.write_catalog:
        catalog = Catalog.from_suite()
        args.write_catalog.parent.mkdir(parents=True, exist_ok=True)
        catalog.save(args.write_catalog)
        print(f"{args.write_catalog}: {len(catalog.tasks)} tasks of {len(catalog.embodiments)} robots, "
              f"{args.write_catalog.stat().st_size} bytes")
        return 0
    backbone = train(args)
    print(f"backbone {backbone.hash}: {len(backbone.tasks)} tasks, {len(backbone.embodiments)} embodiments")
    if int(os.environ.get("RANK", "0")) == 0:
        try:
            print(f"loss curve: {plot_loss(args.run_dir / 'metrics.csv', args.run_dir / 'loss.png')}")
        except (ImportError, ValueError) as e:  # no plot extra (a bare GPU image), or no step logged yet
            print(f"no loss curve: {e}")
    return 0
