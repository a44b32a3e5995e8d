"""Which expert generates which task, and how hard it tries.

Each task has a base planner (horizon and samples sized to its dynamics, measured on one core); an expert
kind picks the update rule, and the stage scales the sampling budget, giving the spread of expert quality
the meta-training data needs (adjacent stages = similar quality). The learned kind `sac` instead takes the
actor snapshot at that fraction of its training (see `policies`). Held-out tasks' demonstrations always
use the top stage.
"""

from dataclasses import replace
from typing import Literal

from metacontroller.model.data.splits import default_splits
from metacontroller.model.experts.planner import PlannerConfig
from metacontroller.model.suite import TASKS

ExpertKind = Literal["mppi", "cem", "sac"]
KINDS: tuple[ExpertKind, ...] = ("mppi", "cem", "sac")
PLANNERS: tuple[ExpertKind, ...] = ("mppi", "cem")
"""The kinds that plan with the simulator (`sac` is a trained policy)."""
STAGE_BUDGETS = (0.25, 0.5, 1.0)
"""Sampling budget of each stage relative to the task's base planner (sac: fraction of training steps)."""
TOP_STAGE = len(STAGE_BUDGETS) - 1
STAGE_BLOCK = 10
"""Consecutive trajectory ids per stage for training tasks: ids 0-9 stage 0, 10-19 stage 1, then top."""

_LIGHT = PlannerConfig(samples=64, horizon=20)
_BY_EMBODIMENT = {
    "acrobot": PlannerConfig(samples=128, horizon=60, knots=6),
    "ball_in_cup": PlannerConfig(samples=128, horizon=25, knots=5, noise=0.5),
    "cartpole": PlannerConfig(samples=64, horizon=50, knots=5),
    "cartpole_two": PlannerConfig(samples=256, horizon=75, knots=8, noise=0.4),
    # Gait-rate control needs more knots; cheetah rollouts are cheap (one physics step per frame). run, CEM,
    # seed 0: 768 x 20 steps x 8 knots -> 179 over 200 steps (18 CPU s); this -> 211 (50 s), 626 over 500.
    "cheetah": PlannerConfig(samples=1536, horizon=30, knots=10, noise=0.5),
    "hopper": PlannerConfig(samples=128, horizon=40, knots=5, noise=0.4),
    "pendulum": PlannerConfig(samples=64, horizon=50, knots=5),
    "point_mass": PlannerConfig(samples=64, horizon=25),
    # Balance needs a 1.5 s look-ahead; a 2x coarser planning timestep pays for it.
    "walker": PlannerConfig(samples=192, horizon=30, knots=6, noise=0.4, uniform_fraction=0.1, coarsen=2),
    "wolf": PlannerConfig(samples=144, horizon=20, knots=5, noise=0.4, uniform_fraction=0.1, coarsen=2),
}
_BY_TASK = {
    "cartpole-swingup": PlannerConfig(samples=128, horizon=50, knots=5),
    "pendulum-spin": PlannerConfig(samples=32, horizon=25),
}


DEFAULT_KIND: dict[str, ExpertKind] = {
    "cheetah": "sac", "hopper": "sac", "walker": "sac", "wolf": "sac",
    "cheetah-legs_up": "cem", "walker-lie_down": "cem",
}  # fmt: skip
"""Task, else its embodiment -> the expert kind that measured best (MPPI elsewhere). Hopper: the planner
stays near 130 on hop and cannot stand up from lying starts; SAC with height shaping gets 180 on hop.
Held-out walker walk-backwards and the wolf's tasks: no method imitated the CEM planner's demos
(normalized ~0 for all three: re-planned actions are no smooth function of the state); from SAC's,
FS-DT's wolf walk rose from -1.6 to 39.7 (results/README.md, fifteenth session). Training tasks move
to SAC one by one, so that meta-training sees imitable data, even where the planner's returns are
higher (walker stand 923 vs 967, arabesque 807 vs 866; the returns of both: README, the SAC experts
table; datasets/SCORES.md)."""


def default_kind(task: str) -> ExpertKind:
    return DEFAULT_KIND.get(task) or DEFAULT_KIND.get(TASKS[task].embodiment, "mppi")


EPISODES = {"reacher-hard": 150, "reacher_three-hard": 150}
"""Training tasks with more trajectories than the rule of `default_episodes`: more targets for the reacher
family, whose held-out reacher-four reaches a target that differs per episode."""


def default_episodes(task: str, kind: ExpertKind) -> int:
    """Trajectories of a task: a held-out task's `min_demos` (15); 30 per training task, 45 where a SAC policy
    demonstrates it (15 more top-stage ones cost a policy seconds and a planner CPU-hours), or as `EPISODES`
    says."""
    if TASKS[task].split == "test":
        return default_splits().min_demos
    return EPISODES.get(task) or (45 if kind == "sac" else 30)


def base_config(task: str) -> PlannerConfig:
    return _BY_TASK.get(task) or _BY_EMBODIMENT.get(TASKS[task].embodiment, _LIGHT)


def planner_config(task: str, kind: ExpertKind, stage: int) -> PlannerConfig:
    """The planner of expert `kind` at quality `stage` on `task`."""
    if kind not in PLANNERS:
        raise ValueError(f"expert kind {kind!r} is no planner; planners: {PLANNERS}")
    if not 0 <= stage <= TOP_STAGE:
        raise ValueError(f"stage {stage} outside 0..{TOP_STAGE}")
    config = base_config(task)
    if kind == "cem":
        # Three refinement rounds of a third of the samples: about the same rollouts per replanning.
        samples = max(16, config.samples // 3)
        config = replace(config, method="cem", iterations=3, samples=samples, elites=max(4, samples // 8))
    return config.scaled(STAGE_BUDGETS[stage])


def stage_of(task: str, index: int) -> int:
    """Quality stage of trajectory `index`: held-out demos are top-stage; training ids rise in blocks."""
    if TASKS[task].split == "test":
        return TOP_STAGE
    return min(index // STAGE_BLOCK, TOP_STAGE)
