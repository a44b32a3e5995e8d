"""Sampling-based MPC on the true simulator: MPPI or CEM over a few linearly interpolated control knots.

Every `replan_every` control steps the previous plan is shifted to the current time and kept as one
sample; the others perturb it with Gaussian noise (and a fraction are uniformly random, which gets a robot
out of local minima such as lying at its joint limits). All samples are rolled out in one batched
`mujoco.rollout` call on a single thread (one thread per worker process), scored with the task's
vectorized true reward plus optional planning-only shaping.
"""

from dataclasses import dataclass, replace
from typing import Literal

import mujoco
import numpy as np
from mujoco import rollout

from metacontroller.model.experts.probes import PlanningModel
from metacontroller.model.experts.rewards import REWARDS
from metacontroller.model.experts.shaping import SHAPING
from metacontroller.model.suite import ACTION_REPEAT, TaskEnv

Method = Literal["mppi", "cem"]
FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


@dataclass(frozen=True)
class PlannerConfig:
    method: Method = "mppi"
    """`mppi`: exponentially return-weighted mean; `cem`: refit mean and spread to the elite samples."""
    samples: int = 64
    """Rollouts per iteration (including the kept previous plan)."""
    iterations: int = 1
    """Sample-and-update rounds per replanning."""
    horizon: int = 25
    """Planning horizon in control steps."""
    knots: int = 4
    """Control knots over the horizon, linearly interpolated."""
    noise: float = 0.3
    """Standard deviation of the perturbations, as a fraction of the half control range."""
    temperature: float = 0.1
    """MPPI temperature, relative to the spread of the sampled returns."""
    elites: int = 8
    """CEM: samples kept to refit the distribution."""
    uniform_fraction: float = 0.0
    """Fraction of samples drawn uniformly from the control range."""
    replan_every: int = 2
    """Control steps between replannings."""
    coarsen: int = 1
    """Plan with a physics timestep this many times the task's (fewer, cheaper steps; a longer horizon)."""

    def scaled(self, budget: float) -> "PlannerConfig":
        """The same planner with `budget` times the samples (a weaker or stronger expert)."""
        samples, elites = max(8, round(self.samples * budget)), max(2, round(self.elites * budget))
        return replace(self, samples=samples, elites=elites)


class SamplingPlanner:
    def __init__(self, env: TaskEnv, config: PlannerConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.planning = PlanningModel(env)
        self.reward = REWARDS[env.name]
        self.shaping = SHAPING.get(env.name)
        self.data = mujoco.MjData(self.planning.model)  # a single MjData: rollout runs on one thread
        self.low, self.high = env.action_bounds()
        model = env.physics.model.ptr
        # Physics steps per environment step, and per control step (the action is held for both frames).
        self.frame = round(env.env.control_timestep() / (model.opt.timestep * config.coarsen))
        planned = self.frame * config.coarsen * model.opt.timestep
        if self.frame < 1 or abs(planned - env.env.control_timestep()) > 1e-9:
            raise ValueError(f"coarsen={config.coarsen} does not divide the control step of {env.name}")
        self.planning.model.opt.timestep = model.opt.timestep * config.coarsen
        self.per_control = ACTION_REPEAT * self.frame
        times = np.linspace(0, config.horizon - 1, config.knots)
        self.knot_times = times
        # Interpolation weights: knot values [K, nu] -> per-control-step values [H, nu].
        eye = np.eye(config.knots)
        steps = np.arange(config.horizon)
        self.weights = np.stack([np.interp(steps, times, eye[k]) for k in range(config.knots)], 1)
        self.plan = np.tile((self.low + self.high) / 2, (config.knots, 1))
        self.since_plan = config.replan_every  # forces a plan on the first step

    def reset(self, env: TaskEnv) -> None:
        self.planning.sync(env)
        self.plan = np.tile((self.low + self.high) / 2, (self.config.knots, 1))
        self.since_plan = self.config.replan_every

    def act(self, env: TaskEnv) -> np.ndarray:
        """The action for the current control step (replanning first when it is due)."""
        if self.since_plan >= self.config.replan_every:
            self._shift(self.since_plan)
            self._optimize(env)
            self.since_plan = 0
        action = self.weights[self.since_plan] @ self.plan
        self.since_plan += 1
        return np.clip(action, self.low, self.high)

    def _shift(self, steps: int) -> None:
        """Re-time the plan `steps` control steps later, holding its last value past its end."""
        times = np.minimum(self.knot_times + steps, self.knot_times[-1])
        old = self.plan
        self.plan = np.stack([np.interp(times, self.knot_times, old[:, u]) for u in range(old.shape[1])], 1)

    def _optimize(self, env: TaskEnv) -> None:
        cfg = self.config
        half = (self.high - self.low) / 2
        mean, std = self.plan, np.full_like(self.plan, cfg.noise) * half
        state = np.empty(mujoco.mj_stateSize(self.planning.model, FULL))
        mujoco.mj_getState(env.physics.model.ptr, env.physics.data.ptr, state, FULL)
        for _ in range(cfg.iterations):
            knots = mean + std * self.rng.standard_normal((cfg.samples, *mean.shape))  # (N, K, nu)
            n_uniform = int(cfg.uniform_fraction * cfg.samples)
            if n_uniform:
                knots[-n_uniform:] = self.rng.uniform(self.low, self.high, (n_uniform, *mean.shape))
            knots[0] = self.plan
            knots = np.clip(knots, self.low, self.high)
            returns = self._score(knots, state, env.physics.data.qacc_warmstart)
            if cfg.method == "mppi":
                spread = max(float(returns.max() - returns.min()), 1e-9)
                w = np.exp((returns - returns.max()) / (cfg.temperature * spread))
                mean = np.einsum("n,nku->ku", w / w.sum(), knots)
            else:
                elites = knots[np.argsort(returns)[-cfg.elites:]]
                mean, std = elites.mean(0), np.maximum(elites.std(0), 0.05 * half)
        self.plan = mean

    def _score(self, knots: np.ndarray, state: np.ndarray, warmstart: np.ndarray) -> np.ndarray:
        """Planned return of each knot sequence [N, K, nu] from `state`."""
        steps = np.clip(np.einsum("hk,nku->nhu", self.weights, knots), self.low, self.high)  # (N, H, nu)
        controls = np.repeat(steps, self.per_control, axis=1)  # (N, H * per_control, nu)
        # One extra physics step: rollout records sensors of the state *before* each step.
        controls = np.concatenate([controls, controls[:, -1:]], 1)
        _, sensordata = rollout.rollout(
            self.planning.model, self.data, state[None], controls, initial_warmstart=warmstart[None]
        )
        ends = np.arange(1, steps.shape[1] * ACTION_REPEAT + 1) * self.frame  # states after each env step
        readings = self.planning.readings(sensordata[:, ends])
        applied = controls[:, ends - 1]
        value = self.reward(readings, applied, self.planning)
        if self.shaping is not None:
            value = value + self.shaping(readings, applied, self.planning)
        return value.sum(1)
