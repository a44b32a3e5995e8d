"""Committed SAC experts: one small safetensors file per task, `policies/<task>.safetensors`.

The file holds the deterministic actor of each quality stage as float16 tensors `stage<k>.<parameter>`
(stage k = the training snapshot nearest `STAGE_BUDGETS[k]` times the steps of the best-evaluated one,
which is the top stage), and JSON metadata: `format` ("sac-actor"), `task`, `obs_dim`, `act_dim`,
`hidden`, `keep` (the qpos indices observed), `stages` (per stage: training step, frames, evaluation
return), `training` (the run's `SacConfig`) and `training_cpu_seconds` (the whole run's, at export).
Loading needs only this module and torch, not the training code's checkpoint.

Written by `python -m metacontroller.model.experts.sac ... --export` (see that module).
"""

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from metacontroller.model.atomic import write_atomically
from metacontroller.model.experts.configs import STAGE_BUDGETS, TOP_STAGE
from metacontroller.model.experts.sac import Actor, kept_qpos, observation_vector, to_control
from metacontroller.model.suite import TaskEnv

POLICY_DIR = Path(__file__).parent / "policies"
FORMAT = "sac-actor"


def policy_path(task: str, root: Path | None = None) -> Path:
    return (root or POLICY_DIR) / f"{task}.safetensors"


def _progress(run_dir: Path) -> list[dict[str, Any]]:
    lines = [json.loads(s) for s in (run_dir / "progress.jsonl").read_text().splitlines() if s.strip()]
    if not lines:
        raise ValueError(f"{run_dir} has no evaluated snapshot yet")
    return lines


def _stage_snapshots(lines: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Progress lines of the snapshots chosen as stages 0..TOP_STAGE."""
    top = max(lines, key=lambda line: (line["eval_return"], line["step"]))  # a tie: the longer-trained
    return [min(lines, key=lambda line: abs(line["step"] - budget * top["step"])) for budget in STAGE_BUDGETS]


def export(task: str, run_dir: Path, root: Path | None = None) -> Path:
    """Write the stage actors of a SAC run on `task` to `policy_path(task, root)`."""
    tensors: dict[str, torch.Tensor] = {}
    lines = _progress(run_dir)
    stages = _stage_snapshots(lines)
    hidden = 0
    for k, line in enumerate(stages):
        state = torch.load(run_dir / "snapshots" / f"{line['step']:08d}.pt", weights_only=True)
        hidden = state["trunk.0.weight"].shape[0]
        tensors |= {f"stage{k}.{name}": value.to(torch.float16).contiguous() for name, value in state.items()}
    env = TaskEnv(task)
    keep = kept_qpos(env.info.embodiment)
    meta = dict(format=FORMAT, task=task, obs_dim=len(keep) + env.spec.nv + env.spec.extras_dim,
                act_dim=env.spec.nu, hidden=hidden, keep=keep.tolist(),
                stages=[{k: s[k] for k in ("step", "frames", "eval_return")} for s in stages],
                training=json.loads((run_dir / "config.json").read_text()),
                training_cpu_seconds=max(line["cpu_seconds"] for line in lines))
    path = policy_path(task, root)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, lambda tmp: save_file(tensors, tmp, metadata={"meta": json.dumps(meta)}))
    return path


def read_policy_meta(task: str, root: Path | None = None) -> dict[str, Any] | None:
    """The JSON metadata of `task`'s committed policy, or None when it has none."""
    path = policy_path(task, root)
    if not path.exists():
        return None
    with safe_open(str(path), "pt") as f:
        return dict(json.loads(f.metadata()["meta"]))


class SacExpert:
    """The committed actor of one stage, behind the planner's interface (`reset`, `act`)."""

    def __init__(self, env: TaskEnv, stage: int = TOP_STAGE, root: Path | None = None) -> None:
        path = policy_path(env.name, root)
        meta = read_policy_meta(env.name, root)
        if meta is None:
            raise FileNotFoundError(f"no SAC policy for {env.name} at {path}; train and export one first")
        with safe_open(str(path), "pt") as f:
            prefix = f"stage{stage}."
            names = [k for k in f.keys() if k.startswith(prefix)]  # noqa: SIM118 (safe_open is no dict)
            state = {k[len(prefix):]: f.get_tensor(k).float() for k in names}
        if meta.get("format") != FORMAT or meta["task"] != env.name:
            raise ValueError(f"{path} is not a {FORMAT} policy of {env.name}")
        self.actor = Actor(meta["obs_dim"], meta["act_dim"], meta["hidden"])
        self.actor.load_state_dict(state)
        self.keep = np.array(meta["keep"])
        self.low, self.high = env.action_bounds()
        self.settings = dict(kind="sac", policy=path.name, stage=stage, **meta["stages"][stage])
        """What datagen records as the trajectory's `planner` metadata."""

    def reset(self, env: TaskEnv) -> None:
        """Stateless policy: nothing to reset (the planner's interface)."""

    def act(self, env: TaskEnv) -> np.ndarray:
        x = torch.from_numpy(observation_vector(env.observation(), self.keep))
        with torch.no_grad():
            return to_control(self.actor.act(x).numpy(), self.low, self.high)
