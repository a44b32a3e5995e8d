"""Run one expert episode on a suite task and record it as a Trajectory."""

import time
import zlib
from dataclasses import asdict
from typing import Protocol

import numpy as np

from metacontroller.model.data.format import Trajectory, TrajectoryMeta
from metacontroller.model.experts.configs import KINDS, ExpertKind, planner_config, stage_of
from metacontroller.model.experts.planner import SamplingPlanner
from metacontroller.model.suite import EPISODE_STEPS, TaskEnv


class Expert(Protocol):
    """A planner or a trained policy: `act` returns the controls for the env's current state."""

    def reset(self, env: TaskEnv) -> None: ...

    def act(self, env: TaskEnv) -> np.ndarray: ...


def make_expert(
    env: TaskEnv, kind: ExpertKind, stage: int, rng: np.random.Generator
) -> tuple[Expert, dict]:
    """The expert of `kind` at `stage` on `env`'s task, and its settings for the trajectory's metadata."""
    if kind == "sac":
        import torch

        from metacontroller.model.experts.policies import SacExpert

        torch.set_num_threads(1)  # one thread per worker process, like the planners' rollouts
        policy = SacExpert(env, stage)
        return policy, policy.settings
    config = planner_config(env.name, kind, stage)
    return SamplingPlanner(env, config, rng), asdict(config)


def expert_episode(
    task: str, index: int, kind: ExpertKind = "mppi", stage: int | None = None, steps: int = EPISODE_STEPS
) -> Trajectory:
    """Trajectory `index` of `task`: initial-state seed = index; noise seed (task, index, kind)."""
    stage = stage_of(task, index) if stage is None else stage
    wall, cpu = time.perf_counter(), time.process_time()
    env = TaskEnv(task)
    obs = env.reset(seed=index)
    init_state = env.physics_state()
    rng = np.random.default_rng([zlib.crc32(task.encode()), index, KINDS.index(kind)])
    expert, settings = make_expert(env, kind, stage, rng)
    expert.reset(env)
    rows: dict[str, list] = {"qpos": [], "qvel": [], "extras": [], "action": [], "reward": []}
    for _ in range(steps):
        action = expert.act(env)
        rows["qpos"].append(obs.qpos)
        rows["qvel"].append(obs.qvel)
        rows["extras"].append(obs.extras)
        rows["action"].append(action)
        obs, reward = env.step(action)
        rows["reward"].append(reward)
    arrays = {k: np.array(v, dtype=np.float64) for k, v in rows.items()}
    arrays["extras"] = arrays["extras"].reshape(steps, env.spec.extras_dim)
    meta = TrajectoryMeta(
        task=task,
        embodiment=env.info.embodiment,
        embodiment_id=env.spec.id,
        expert=kind,
        stage=stage,
        seed=index,
        index=index,
        steps=steps,
        episode_return=float(arrays["reward"].sum()),
        cpu_seconds=time.process_time() - cpu,
        wall_seconds=time.perf_counter() - wall,
        planner=settings,
    )
    return Trajectory(**arrays, init_state=init_state, meta=meta)
