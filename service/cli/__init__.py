"""`metacontroller`: the one command-line entry point.

`metacontroller COMMAND [FLAGS]`: each command is a module here with a typed `Args` dataclass (its fields'
docstrings become `--help`) and `run(args) -> int`. Modules are imported lazily, so `--help` and light
commands never pay for torch.
"""

import importlib
import os
import sys

import tyro

from metacontroller.model.errors import InvalidInputError

COMMANDS = {
    "serve": "Run the REST + gRPC server.",
    "quickstart": "Serve, fine-tune a held-out robot from 5 demos, drive it, print score and latency.",
    "suite": "List the 39 tasks and 13 embodiments.",
    "embodiment": "Inspect the token layout of an MJCF file.",
    "datagen": "Generate expert demonstrations.",
    "data": "Summarize the datasets.",
    "train": "Meta-train the backbone.",
    "finetune": "Fine-tune an adapter on a few demonstrations.",
    "evaluate": "Evaluate an adapter on a task's evaluation states.",
    "metamorph": "Meta-train the MetaMorph baseline (for table1).",
    "table1": "Reproduce the paper's Table 1: ours vs. FS-DT and MetaMorph on the held-out tasks.",
    "audit": "Score every snapshot of one table run on more states: what choosing on 10 states costs.",
    "bench": "Benchmark action latency and fine-tuning time.",
}


def _usage() -> str:
    lines = [
        "usage: metacontroller COMMAND [FLAGS]   (metacontroller COMMAND --help for flags)",
        "",
        "commands:",
    ]
    lines += [f"  {name:12s} {text}" for name, text in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    command = argv[0]
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless: dm_control must not look for an X display
    try:
        module = importlib.import_module(f"metacontroller.service.cli.{command}")
    except ModuleNotFoundError as e:
        if command not in COMMANDS or e.name == f"metacontroller.service.cli.{command}":
            print(f"metacontroller: unknown command {command!r}\n\n{_usage()}", file=sys.stderr)
            return 2
        raise
    try:
        args = tyro.cli(module.Args, args=argv[1:], prog=f"metacontroller {command}",
                        description=module.__doc__)  # fmt: skip
        return int(module.run(args) or 0)
    except InvalidInputError as e:  # bad flags or input files: the message, not a traceback
        print(f"metacontroller {command}: error: {e.message}", file=sys.stderr)
        return 2
