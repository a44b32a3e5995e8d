"""Reproduce the paper's Table 1: k-shot behaviour cloning on the 8 held-out tasks, ours vs. FS-DT and
MetaMorph, normalized scores on the 20 evaluation states. Writes RESULTS/table1-<k>shot.json and .md;
finished (method, task) cells are cached under RESULTS/table1-<k>shot/, so an interrupted run resumes,
and the table shows every cell cached there with the same settings (rerunning one keeps the others).
MetaMorph needs its meta-trained model first: `metacontroller metamorph`."""

import json
import shlex
import sys

from metacontroller.model.eval.table import TableConfig

Args = TableConfig


def run(args: TableConfig) -> int:
    from metacontroller.model.eval.table import run_table

    def show(event: dict) -> None:
        print(json.dumps(event), file=sys.stderr)

    table = run_table(args, command=shlex.join(["metacontroller", *sys.argv[1:]]), on_event=show)
    averages = {m: row["average"]["normalized_mean"] for m, row in table["methods"].items()}
    print(json.dumps({"json": str(args.results / f"{args.name}.json"),
                      "markdown": str(args.results / f"{args.name}.md"), "average": averages}))
    return 0
