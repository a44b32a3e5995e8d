"""Fine-tune an adapter for a suite task on its fixed k-shot demonstrations (selection on the
selection states, never the evaluation states)."""

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from metacontroller.model.train.finetune import FinetuneConfig


@dataclass(frozen=True)
class Args:
    task: str
    """Suite task, e.g. hopper-stand (usually a held-out task)."""
    shots: int = 5
    """Demonstrations to learn from (the committed 5- and 3-shot subsets)."""
    backbone: str = "shipped"
    """`shipped`, `random` or a backbone directory."""
    steps: int = FinetuneConfig.steps
    learning_rate: float = FinetuneConfig.learning_rate
    batch_size: int = FinetuneConfig.batch_size
    """Query windows per step."""
    select_every: int = 300
    """Score a snapshot on the selection states every this many steps (0: keep the last)."""
    temperatures: tuple[float, ...] = FinetuneConfig.temperatures
    """sigma's attention temperatures at serving; with several, the selection states choose one."""
    action_gains: tuple[float, ...] = FinetuneConfig.action_gains
    """Factors on the action head's output before its tanh at serving; with several, the selection states
    choose one (after the temperature)."""
    lora_rank: int | None = FinetuneConfig.lora_rank
    """Rank of the adapter's LoRA factors (default: the backbone's)."""
    output: Path | None = None
    """Adapter file (default: results/adapters/<task>-<shots>shot.safetensors)."""
    threads: int = 0
    """torch threads (0: torch's default)."""


def run(args: Args) -> int:
    import torch

    from metacontroller.model.eval.fewshot import finetune_on_task
    from metacontroller.model.train.plots import plot_selection_curve
    from metacontroller.model.weights import load_backbone

    if args.threads:
        torch.set_num_threads(args.threads)
    backbone = load_backbone(args.backbone)
    config = FinetuneConfig(steps=args.steps, learning_rate=args.learning_rate, batch_size=args.batch_size,
                            select_every=args.select_every, temperatures=args.temperatures,
                            action_gains=args.action_gains, lora_rank=args.lora_rank)  # fmt: skip

    def show(event: dict) -> None:
        print(json.dumps(event), file=sys.stderr)

    adapter = finetune_on_task(backbone, args.task, args.shots, config, on_event=show)
    output = args.output or Path("results/adapters") / f"{args.task}-{args.shots}shot.safetensors"
    output.parent.mkdir(parents=True, exist_ok=True)
    adapter.save(output)
    metrics = {k: v for k, v in adapter.metadata["metrics"].items() if k != "curve"}
    curve = adapter.metadata["metrics"].get("curve")
    if curve:
        try:
            metrics["curve_plot"] = str(plot_selection_curve(
                curve, output.with_suffix(".curve.png"), f"{args.task}, {args.shots}-shot"))
        except ImportError as e:  # the plot extra is optional
            print(f"no learning-curve plot: {e}", file=sys.stderr)
    print(json.dumps({"adapter": str(output), **metrics}))
    return 0
