"""Evaluate an adapter on its task's 20 evaluation initial states: return and normalized score.

`--seen-task` instead evaluates a training task with the backbone's own meta-trained slots (no
fine-tuning): how well meta-training learned the tasks it saw, closed-loop. `--open-loop N` measures the
action error on N expert trajectories outside the support instead of rolling out."""

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal


@dataclass(frozen=True)
class Args:
    adapter: Path | None = None
    """Adapter file written by `metacontroller finetune`."""
    seen_task: str | None = None
    """Instead of --adapter: a training task of the backbone, run with its meta-trained slots and 5 of
    its best-stage trajectories as support."""
    any_task: bool = False
    """With --seen-task: run on the embodiment's task-agnostic slot instead of the task's (a backbone
    meta-trained with --any-task), so the task must be read from the demos."""
    backbone: str = "shipped"
    """`shipped`, `random` or a backbone directory (must be the adapter's)."""
    seeds: Literal["eval", "selection"] = "eval"
    """Which fixed initial states."""
    temperature: float | None = None
    """sigma's attention temperature to serve the adapter at, instead of its own (`matching_temperature`)."""
    action_gain: float | None = None
    """Factor on the action head's output before its tanh to serve the adapter at, instead of its own
    (`action_gain`)."""
    action_noise: float = 0.0
    """Uniform action noise as a fraction of each actuator's range (paper: 0.02, 0.05, 0.1)."""
    video: Path | None = None
    """Write the first episode as an animated GIF."""
    output: Path | None = None
    """JSON result file (a markdown table is written beside it)."""
    open_loop: int = 0
    """Instead of rollouts: the policy fed the states of this many of the task's trajectories outside the
    support (best stage first), its actions against the expert's (MSE, a zero policy's MSE, correlation), and
    the MSE once more with the support's actions negated (unchanged: the policy ignores its demos)."""
    open_loop_steps: int = 200
    """Steps compared per trajectory with --open-loop (0: all)."""


def run(args: Args) -> int:
    from metacontroller.model.data.splits import load_splits
    from metacontroller.model.eval.fewshot import demonstrations, evaluate, score, seen_task_adapter
    from metacontroller.model.nn.inference import is_positive_number
    from metacontroller.model.train.adapter import Adapter
    from metacontroller.model.weights import load_backbone

    if (args.adapter is None) == (args.seen_task is None):
        raise SystemExit("give exactly one of --adapter and --seen-task")
    if args.open_loop < 0 or args.open_loop_steps < 0:
        raise SystemExit(f"--open-loop ({args.open_loop}) and --open-loop-steps ({args.open_loop_steps}) "
                         "must be >= 0")  # fmt: skip
    for flag, value in (("--temperature", args.temperature), ("--action-gain", args.action_gain)):
        if value is not None and not is_positive_number(value):
            raise SystemExit(f"{flag} must be a positive number, got {value}")
    backbone = load_backbone(args.backbone)
    if args.seen_task is not None:
        try:
            adapter, demos = seen_task_adapter(backbone, args.seen_task, any_task=args.any_task)
        except KeyError as e:
            raise SystemExit(str(e.args[0])) from None
        task = args.seen_task
    else:
        adapter = Adapter.load(args.adapter, backbone_hash=backbone.hash)
        task = adapter.metadata["task"]
        demos = demonstrations(task, tuple(adapter.metadata.get("demo_ids", range(5))))
    overrides = {key: value for key, value in (("matching_temperature", args.temperature),
                                               ("action_gain", args.action_gain)) if value is not None}
    adapter = replace(adapter, metadata={**adapter.metadata, **overrides})
    if args.open_loop:
        from dataclasses import asdict

        from metacontroller.model.eval.fewshot import task_runtime
        from metacontroller.model.eval.open_loop import negated_actions, open_loop_error, unseen_trajectories

        trajectories = unseen_trajectories(task, [d.meta.index for d in demos], args.open_loop)
        if not trajectories:
            raise SystemExit(f"{task} has no trajectories outside the support to compare with")
        runtime = task_runtime(backbone, adapter, task, demos)
        error = open_loop_error(runtime.new_group(), trajectories, args.open_loop_steps)
        negated = task_runtime(backbone, adapter, task, negated_actions(demos))
        negated_mse = open_loop_error(negated.new_group(), trajectories, args.open_loop_steps).mse
        ids = [t.meta.index for t in trajectories]
        report = {"task": task, "trajectories": ids, **asdict(error), "negated_support_mse": negated_mse}
        print(json.dumps(report))
        return 0
    splits = load_splits()
    seeds = splits.eval_seeds if args.seeds == "eval" else splits.selection_seeds
    result = score(task, evaluate(backbone, adapter, task, demos, seeds, args.action_noise, args.video))
    report = {
        "task": task,
        "adapter": str(args.adapter) if args.adapter else adapter.metadata["slots"],
        "seeds": args.seeds,
        "temperature": adapter.matching_temperature,
        "action_gain": adapter.action_gain,
        "action_noise": args.action_noise,
        "return_mean": result.returns.mean,
        "return_stderr": result.returns.stderr,
        "normalized_mean": result.normalized_mean,
        "normalized_stderr": result.normalized_stderr,
        "expert": result.expert,
        "random": result.random,
        "returns": list(result.returns.returns),
    }
    print(json.dumps(report))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(report, indent=1) + "\n")
        args.output.with_suffix(".md").write_text(
            "| task | return | normalized |\n|---|---|---|\n"
            f"| {task} | {result.returns.mean:.1f} ± {result.returns.stderr:.1f} | "
            f"{result.normalized_mean:.1f} ± {result.normalized_stderr:.1f} |\n"
        )
    return 0
