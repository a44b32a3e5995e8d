"""Meta-train the MetaMorph baseline on the training tasks' datasets (behaviour cloning, no task identity)
with our backbone's budget; resumes from RUN_DIR/checkpoint.pt and writes RUN_DIR/model for `table1`."""

import json
import logging
import sys

from metacontroller.model.train.metamorph import MetaMorphTrainConfig

Args = MetaMorphTrainConfig


def run(args: MetaMorphTrainConfig) -> int:
    from metacontroller.model.train.metamorph import meta_train

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")

    def show(event: dict) -> None:
        print(json.dumps(event), file=sys.stderr)

    checkpoint = meta_train(args, on_event=show)
    print(json.dumps({"model": str(args.run_dir / "model"), "tasks": len(checkpoint.info["tasks"]),
                      "final_loss": checkpoint.info["metrics"].get("final_loss")}))
    return 0
