"""Soft actor-critic (Haarnoja et al., 2018) on a suite task's state: the learned expert kind `sac`.

The planner is weak where a good behaviour needs a long look-ahead (hopper hop: ~130); an off-policy
learner trained for hours on one core is the other way there. Observation = the task's `qpos` without
translation-invariant root coordinates, `qvel` and `extras` (what dm_control's own hopper observation
holds). One torch thread; the run folder holds a resumable checkpoint (networks, optimizers, replay buffer,
counters; rewritten atomically every few minutes), `progress.jsonl` (one JSON line per evaluation) and the
deterministic actor of every evaluation in `snapshots/`. `metacontroller.model.experts.policies` exports
three of them (the stages) as the compact file datagen uses.

Train (resumable: rerun the same command to continue); `--export` then writes the stage actors for datagen:
    python -m metacontroller.model.experts.sac --task hopper-hop --run-dir runs/sac/hop --hours 3 --export
"""

import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import tyro
from torch import nn
from torch.nn import functional as F

from metacontroller.model.atomic import drop_lines_after, write_atomically
from metacontroller.model.suite import TaskEnv, embodiment_spec, hopper
from metacontroller.model.suite.environment import Observation

log = logging.getLogger(__name__)
EVAL_SEEDS = tuple(range(300000, 300010))
"""Initial states that pick the snapshots: disjoint from demos (0-14), evaluation and selection seeds."""
LOG_STD_RANGE = (-5.0, 2.0)


def _hopper_rise(env: TaskEnv) -> float:
    """Torso-over-foot height as a fraction of the standing height, in [0, 1]."""
    return float(np.clip(env.physics.height(), 0.0, hopper.STAND_HEIGHT)) / hopper.STAND_HEIGHT


POTENTIALS: dict[str, Callable[[TaskEnv], float]] = {"hopper": _hopper_rise}
"""Embodiment -> shaping potential phi (see `SacConfig.shaping`)."""


@dataclass(frozen=True)
class SacConfig:
    hidden: int = 256
    """Width of the two hidden layers of actor and critics."""
    batch: int = 256
    """Transitions per gradient step."""
    lr: float = 3e-4
    """Adam step size of actor, critics and temperature."""
    gamma: float = 0.99
    """Discount per control step."""
    n_step: int = 3
    """Multi-step TD targets: rewards reach back faster (the hop speed term is far from the first hops)."""
    tau: float = 0.005
    """Polyak rate of the target critics."""
    init_temperature: float = 0.1
    """Initial entropy temperature alpha (tuned toward entropy = -action dims)."""
    buffer: int = 1_000_000
    """Replay capacity in transitions."""
    random_steps: int = 5000
    """Uniformly random actions before the first update."""
    update_every: int = 1
    """Environment steps per gradient step (2 halves the compute per frame)."""
    eval_every: int = 10000
    """Environment steps between deterministic evaluations (and actor snapshots)."""
    eval_episodes: int = 3
    """Episodes per evaluation (initial states `EVAL_SEEDS`)."""
    checkpoint_minutes: float = 5.0
    """Wall minutes between resumable checkpoints."""
    shaping: float = 0.0
    """Weight w of potential-based shaping (Ng et al., 1999) with the embodiment's `POTENTIALS` phi, in
    training only: r + w * (gamma * phi(s') - phi(s)) keeps the optimal policy but pays for rising at once
    (a lying hopper earns nothing until it stands). Evaluations report the true reward."""
    seed: int = 0


def observation_vector(obs: Observation, keep: np.ndarray) -> np.ndarray:
    """The policy input: qpos[keep] (root x dropped), qvel, extras, as float32."""
    return np.concatenate([obs.qpos[keep], obs.qvel, obs.extras]).astype(np.float32)


def kept_qpos(embodiment: str) -> np.ndarray:
    """qpos indices the policy sees: all but translation-invariant root coordinates."""
    spec = embodiment_spec(embodiment)
    dropped = {t.qpos_adr for t in spec.tokens if t.translation_invariant}
    return np.array([i for i in range(spec.nq) if i not in dropped], dtype=np.int64)


class Actor(nn.Module):
    """Tanh-squashed Gaussian policy pi(a|s), actions in [-1, 1] (scaled to the ctrlrange by the caller)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int) -> None:
        super().__init__()
        self.trunk = nn.Sequential(
            nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.head = nn.Linear(hidden, 2 * act_dim)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.head(self.trunk(obs)).chunk(2, -1)  # (B, nu) each
        low, high = LOG_STD_RANGE
        return mean, low + 0.5 * (high - low) * (torch.tanh(log_std) + 1)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterized action and its log-probability (with the tanh change of variables)."""
        mean, log_std = self(obs)
        u = mean + log_std.exp() * torch.randn_like(mean)
        log_prob = (-0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log(1 - tanh(u)^2), written stably.
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), log_prob

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self(obs)[0])


class TwinQ(nn.Module):
    """Two critics Q_1, Q_2 as one batched MLP (one matmul per layer for both)."""

    def __init__(self, in_dim: int, hidden: int, heads: int = 2) -> None:
        super().__init__()
        sizes = [in_dim, hidden, hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(heads, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(heads, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action], -1).expand(len(self.weights[0]), -1, -1)  # (2, B, in)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w)  # (2, B, out)
            if i < len(self.weights) - 1:
                x = F.relu(x)
        return x.squeeze(-1)  # (2, B)


class Replay:
    """Flat ring buffer of (s, a, n-step discounted reward, discount to s', s')."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.action = np.zeros((capacity, act_dim), np.float32)
        self.reward = np.zeros(capacity, np.float32)
        self.discount = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.size = self.cursor = 0

    def add(
        self, obs: np.ndarray, action: np.ndarray, reward: float, discount: float, next_obs: np.ndarray
    ) -> None:
        i = self.cursor
        self.obs[i], self.action[i], self.reward[i], self.discount[i], self.next_obs[i] = (
            obs, action, reward, discount, next_obs,
        )
        self.cursor = (i + 1) % len(self.obs)
        self.size = min(self.size + 1, len(self.obs))

    def sample(self, rng: np.random.Generator, batch: int) -> list[torch.Tensor]:
        i = rng.integers(0, self.size, batch)
        arrays = (self.obs[i], self.action[i], self.reward[i], self.discount[i], self.next_obs[i])
        return [torch.from_numpy(a) for a in arrays]

    def state(self) -> dict[str, np.ndarray | int]:
        n = self.size
        return dict(obs=self.obs[:n], action=self.action[:n], reward=self.reward[:n],
                    discount=self.discount[:n], next_obs=self.next_obs[:n], size=n, cursor=self.cursor)

    def load(self, state: dict) -> None:
        n = int(state["size"])
        for name in ("obs", "action", "reward", "discount", "next_obs"):
            getattr(self, name)[:n] = state[name]
        self.size, self.cursor = n, int(state["cursor"])


class Sac:
    """Actor, twin critics with Polyak targets, and a learned temperature; `update` is one gradient step."""

    def __init__(self, obs_dim: int, act_dim: int, config: SacConfig) -> None:
        self.config = config
        self.actor = Actor(obs_dim, act_dim, config.hidden)
        self.critic = TwinQ(obs_dim + act_dim, config.hidden)
        self.target = TwinQ(obs_dim + act_dim, config.hidden)
        self.target.load_state_dict(self.critic.state_dict())
        self.target.requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(config.init_temperature), requires_grad=True)
        self.target_entropy = -float(act_dim)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr, foreach=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr, foreach=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.lr)

    def update(self, batch: list[torch.Tensor]) -> dict[str, float]:
        obs, action, reward, discount, next_obs = batch
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs)
            soft_v = self.target(next_obs, next_action).min(0).values - alpha * next_log_prob
            target_q = reward + discount * soft_v  # (B,)
        critic_loss = F.mse_loss(self.critic(obs, action), target_q.expand(2, -1))
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        self.critic.requires_grad_(False)  # the actor step must not touch the critics' gradients
        new_action, log_prob = self.actor.sample(obs)
        actor_loss = (alpha * log_prob - self.critic(obs, new_action).min(0).values).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)

        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        with torch.no_grad():
            target: list[torch.Tensor] = list(self.target.parameters())
            online: list[torch.Tensor] = list(self.critic.parameters())
            torch._foreach_lerp_(target, online, self.config.tau)
        return {"losses/critic": critic_loss.item(), "losses/actor": actor_loss.item(), "alpha": alpha.item()}

    def state_dict(self) -> dict:
        return dict(actor=self.actor.state_dict(), critic=self.critic.state_dict(),
                    target=self.target.state_dict(), log_alpha=self.log_alpha.detach().clone(),
                    actor_opt=self.actor_opt.state_dict(), critic_opt=self.critic_opt.state_dict(),
                    alpha_opt=self.alpha_opt.state_dict())

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])


class _NStep:
    """Turns one episode's (s, a, r) stream into n-step transitions; a time limit is not a terminal."""

    def __init__(self, n: int, gamma: float) -> None:
        self.n, self.gamma = n, gamma
        self.pending: list[tuple[np.ndarray, np.ndarray, float]] = []

    def push(
        self, replay: Replay, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray
    ) -> None:
        self.pending.append((obs, action, reward))
        if len(self.pending) == self.n:
            self._emit(replay, next_obs)

    def flush(self, replay: Replay, last_obs: np.ndarray) -> None:
        while self.pending:
            self._emit(replay, last_obs)

    def _emit(self, replay: Replay, next_obs: np.ndarray) -> None:
        ret = sum(self.gamma**k * r for k, (_, _, r) in enumerate(self.pending))
        obs, action, _ = self.pending.pop(0)
        replay.add(obs, action, ret, self.gamma ** (len(self.pending) + 1), next_obs)


def to_control(action: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """[-1, 1] policy output -> the actuators' ctrlrange."""
    return low + (np.asarray(action, np.float64) + 1) * (high - low) / 2


def evaluate(actor: Actor, task: str, seeds: tuple[int, ...] = EVAL_SEEDS) -> list[float]:
    """True returns of the deterministic (mean) policy from the given initial states."""
    env = TaskEnv(task)
    keep = kept_qpos(env.info.embodiment)
    low, high = env.action_bounds()
    returns = []
    for seed in seeds:
        obs, total = env.reset(seed=seed), 0.0
        while not env.done:
            with torch.no_grad():
                a = actor.act(torch.from_numpy(observation_vector(obs, keep))).numpy()
            obs, reward = env.step(to_control(a, low, high))
            total += reward
        returns.append(total)
    return returns


def _save(obj: object, path: Path) -> None:
    # A crash mid-write leaves the previous checkpoint intact.
    write_atomically(path, lambda tmp: torch.save(obj, tmp))


def train(task: str, run_dir: Path, config: SacConfig = SacConfig(), hours: float = 1.0,
          max_steps: int | None = None) -> int:
    """Train (or resume) SAC on `task` for `hours` of wall time or until `max_steps` environment steps;
    returns the environment steps done so far. Checkpoints and evaluations land in `run_dir`."""
    torch.set_num_threads(1)
    env = TaskEnv(task, seed=config.seed)
    if config.shaping and env.info.embodiment not in POTENTIALS:
        raise ValueError(f"shaping={config.shaping}: no potential for {env.info.embodiment} in POTENTIALS")
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "snapshots").mkdir(exist_ok=True)
    keep = kept_qpos(env.info.embodiment)
    low, high = env.action_bounds()
    obs_dim, act_dim = len(keep) + env.spec.nv + env.spec.extras_dim, len(low)
    agent, replay = Sac(obs_dim, act_dim, config), Replay(config.buffer, obs_dim, act_dim)
    rng = np.random.default_rng(config.seed)
    torch.manual_seed(config.seed)
    step, cpu_done, wall_done = 0, 0.0, 0.0
    checkpoint = run_dir / "checkpoint.pt"
    if checkpoint.exists():
        state = torch.load(checkpoint, weights_only=False)
        if state["task"] != task or state["config"] != asdict(config):
            raise ValueError(f"{checkpoint} was trained with {state['task']}, {state['config']}")
        agent.load_state_dict(state["agent"])
        replay.load(state["replay"])
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        env._random.set_state(state["env_rng"])
        step, cpu_done, wall_done = state["step"], state["cpu_seconds"], state["wall_seconds"]
        drop_lines_after(run_dir / "progress.jsonl", step, lambda line: json.loads(line)["step"])
    (run_dir / "config.json").write_text(json.dumps(dict(task=task, **asdict(config)), indent=1))
    potential = POTENTIALS[env.info.embodiment] if config.shaping else (lambda env: 0.0)
    stop = time.perf_counter() + hours * 3600
    wall0, cpu0 = time.perf_counter() - wall_done, time.process_time() - cpu_done
    last_checkpoint, updates, update_time = time.perf_counter(), 0, 0.0
    metrics: dict[str, float] = {}
    while time.perf_counter() < stop and (max_steps is None or step < max_steps):
        obs, episode_return, nstep = env.reset(), 0.0, _NStep(config.n_step, config.gamma)
        x, phi = observation_vector(obs, keep), potential(env)
        while not env.done:
            if step < config.random_steps:
                a = rng.uniform(-1, 1, act_dim).astype(np.float32)
            else:
                with torch.no_grad():
                    a = agent.actor.sample(torch.from_numpy(x)[None])[0][0].numpy()
            obs, reward = env.step(to_control(a, low, high))
            next_x, next_phi = observation_vector(obs, keep), potential(env)
            shaped = reward + config.shaping * (config.gamma * next_phi - phi)
            nstep.push(replay, x, a, shaped, next_x)
            phi = next_phi
            x, episode_return, step = next_x, episode_return + reward, step + 1
            if step >= config.random_steps and step % config.update_every == 0:
                t = time.perf_counter()
                metrics = agent.update(replay.sample(rng, config.batch))
                update_time, updates = update_time + time.perf_counter() - t, updates + 1
            if step % config.eval_every == 0:
                returns = evaluate(agent.actor, task, EVAL_SEEDS[: config.eval_episodes])
                _save(agent.actor.state_dict(), run_dir / "snapshots" / f"{step:08d}.pt")
                line = dict(step=step, frames=2 * step, eval_return=float(np.mean(returns)),
                            eval_returns=returns, train_return=episode_return,
                            updates_per_s=updates / max(update_time, 1e-9),
                            wall_seconds=time.perf_counter() - wall0, cpu_seconds=time.process_time() - cpu0,
                            **metrics)
                with open(run_dir / "progress.jsonl", "a") as f:
                    f.write(json.dumps(line) + "\n")
        nstep.flush(replay, x)
        done = time.perf_counter() >= stop or (max_steps is not None and step >= max_steps)
        if done or time.perf_counter() - last_checkpoint > 60 * config.checkpoint_minutes:
            _save(dict(task=task, config=asdict(config), agent=agent.state_dict(), replay=replay.state(),
                       rng=rng.bit_generator.state, torch_rng=torch.get_rng_state(),
                       env_rng=env._random.get_state(), step=step, wall_seconds=time.perf_counter() - wall0,
                       cpu_seconds=time.process_time() - cpu0), checkpoint)
            last_checkpoint = time.perf_counter()
    return step


@dataclass(frozen=True)
class Args:
    task: str
    """Suite task to learn."""
    run_dir: Path
    """Folder of the checkpoint, progress.jsonl and snapshots/ (rerun with the same one to resume)."""
    hours: float = 1.0
    """Wall-time budget of this invocation."""
    max_steps: int | None = None
    """Stop at this many environment (control) steps in total."""
    export: bool = False
    """Afterwards, write the stage actors to `model/experts/policies/<task>.safetensors`."""
    config: SacConfig = SacConfig()


def main() -> None:
    from metacontroller.model.experts.policies import export

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    args = tyro.cli(Args, description=__doc__)
    steps = train(args.task, args.run_dir, args.config, args.hours, args.max_steps)
    log.info("%s: %d environment steps trained in %s", args.task, steps, args.run_dir)
    if args.export:
        path = export(args.task, args.run_dir)
        log.info("wrote %s (%.0f kB)", path, path.stat().st_size / 1e3)


if __name__ == "__main__":
    main()
