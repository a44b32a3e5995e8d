"""Every task's reward, vectorized over probe readings of many states (a planner's rollouts).

Each function takes `r` (probe name -> array [...] or [..., dim]), `ctrl` [..., nu] (the control applied on
the step that reached the state) and the PlanningModel (for per-episode constants such as target sizes),
and returns rewards [...]. They reproduce `task.get_reward(physics)` exactly (tests check 1e-12); the
suite's custom rewards are reused on a body-state dict of arrays.
"""

from collections.abc import Callable

import numpy as np
from dm_control.utils import rewards

from metacontroller.model.experts.probes import PlanningModel
from metacontroller.model.suite import ball_in_cup as cup
from metacontroller.model.suite import cheetah, hopper, pendulum, walker

INF = float("inf")
PENDULUM_COSINE = float(np.cos(np.deg2rad(8)))
"""dm_control pendulum: the pole counts as up within 8 degrees of vertical."""
HOP_SPEED = 2.0
"""dm_control hopper hop speed (m/s)."""
Readings = dict[str, np.ndarray]
RewardFn = Callable[[Readings, np.ndarray, PlanningModel], np.ndarray]


def _small_control(ctrl: np.ndarray) -> np.ndarray:
    return rewards.tolerance(ctrl, margin=1, value_at_margin=0, sigmoid="quadratic")


def _cheetah_state(r: Readings) -> dict[str, np.ndarray]:
    return {
        "torso_z": r["pos:torso"][..., 2],
        "bfoot_z": r["pos:bfoot"][..., 2],
        "ffoot_z": r["pos:ffoot"][..., 2],
        "speed": r["linvel:torso"][..., 0],
        "pitch_rate": r["qvel:rooty"],
        "upright": r["zaxis:torso"][..., 2],
    }


def _walker_state(r: Readings) -> dict[str, np.ndarray]:
    feet = np.stack([r["pos:right_foot"][..., 2], r["pos:left_foot"][..., 2]])
    return {
        "torso_z": r["pos:torso"][..., 2],
        "foot_high": feet.max(0),
        "foot_low": feet.min(0),
        "feet_min": feet.min(0),
        "thigh_max": np.maximum(r["pos:right_thigh"][..., 2], r["pos:left_thigh"][..., 2]),
        "upright": r["zaxis:torso"][..., 2],
        "speed": r["linvel:torso"][..., 0],
        "pitch_rate": r["qvel:rooty"],
    }


def _planar_walker(speed: float) -> RewardFn:
    """dm_control PlanarWalker: stand (speed 0) or move at `speed`; walker and wolf share it."""

    def reward(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
        standing = rewards.tolerance(
            r["pos:torso"][..., 2], bounds=(walker.STAND_HEIGHT, INF), margin=walker.STAND_HEIGHT / 2
        )
        stand = (3 * standing + (1 + r["zaxis:torso"][..., 2]) / 2) / 4
        if speed == 0:
            return stand
        move = rewards.tolerance(
            r["linvel:torso"][..., 0], bounds=(speed, INF), margin=speed / 2, value_at_margin=0.5,
            sigmoid="linear",
        )
        return stand * (5 * move + 1) / 6

    return reward


def _custom(reward_of_state: Callable, state_of: Callable[[Readings], dict]) -> RewardFn:
    return lambda r, ctrl, pm: np.asarray(reward_of_state(state_of(r)), dtype=np.float64)


def _cheetah_run(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    return rewards.tolerance(
        r["linvel:torso"][..., 0], bounds=(cheetah.RUN_SPEED, INF), margin=cheetah.RUN_SPEED,
        value_at_margin=0, sigmoid="linear",
    )


def _hopper_height(r: Readings) -> np.ndarray:
    return r["com:torso"][..., 2] - r["com:foot"][..., 2]


def _hopper(hopping: bool) -> RewardFn:
    def reward(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
        standing = rewards.tolerance(_hopper_height(r), (hopper.STAND_HEIGHT, 2))
        if hopping:
            return standing * rewards.tolerance(
                r["linvel:torso"][..., 0], bounds=(HOP_SPEED, INF), margin=HOP_SPEED / 2, value_at_margin=0.5,
                sigmoid="linear",
            )
        return standing * (_small_control(ctrl).mean(-1) + 4) / 5

    return reward


def _hop_backwards(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    return hopper.hop_backwards_reward(_hopper_height(r), r["linvel:torso"][..., 0])


def _pendulum_swingup(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    return rewards.tolerance(r["zaxis:pole"][..., 2], (PENDULUM_COSINE, 1))


def _pendulum_spin(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    return pendulum.spin_reward(r["qvel:hinge"])


def _acrobot(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    distance = np.linalg.norm(r["site:target"] - r["site:tip"], axis=-1)
    return rewards.tolerance(distance, bounds=(0, pm.constant("site_size", "target")[0]), margin=1)


def _cartpole(poles: int) -> RewardFn:
    def reward(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
        cosines = np.stack([r[f"zaxis:pole_{i + 1}"][..., 2] for i in range(poles)], -1)
        omegas = np.stack([r[f"qvel:hinge_{i + 1}"] for i in range(poles)], -1)
        centered = (1 + rewards.tolerance(r["qpos:slider"], margin=2)) / 2
        small_control = (4 + _small_control(ctrl)[..., 0]) / 5
        small_velocity = (1 + rewards.tolerance(omegas, margin=5).min(-1)) / 2
        return ((cosines + 1) / 2).mean(-1) * small_control * small_velocity * centered

    return reward


def _point_mass(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    size = pm.constant("geom_size", "target")[0]
    distance = np.linalg.norm(r["geom:target"] - r["geom:pointmass"], axis=-1)
    near = rewards.tolerance(distance, bounds=(0, size), margin=size)
    return near * (_small_control(ctrl).mean(-1) + 4) / 5


def _reacher(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    radii = pm.constant("geom_size", "target")[0] + pm.constant("geom_size", "finger")[0]
    distance = np.linalg.norm(r["geom:target"][..., :2] - r["geom:finger"][..., :2], axis=-1)
    return rewards.tolerance(distance, (0, radii))


def _ball_to_target(r: Readings) -> np.ndarray:
    return r["site:target"][..., [0, 2]] - r["pos:ball"][..., [0, 2]]


def _in_cup(r: Readings, pm: PlanningModel) -> np.ndarray:
    limit = pm.constant("site_size", "target")[[0, 2]] - pm.constant("geom_size", "ball")[0]
    return np.all(np.abs(_ball_to_target(r)) < limit, axis=-1).astype(np.float64)


def _cup_catch(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    return _in_cup(r, pm)


def _cup_spin(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    speed = np.linalg.norm(np.stack([r["qvel:ball_x"], r["qvel:ball_z"]], -1), axis=-1)
    return cup.spin_reward(_in_cup(r, pm), np.linalg.norm(_ball_to_target(r), axis=-1), speed)


REWARDS: dict[str, RewardFn] = {
    "acrobot-swingup": _acrobot,
    "ball_in_cup-catch": _cup_catch,
    "ball_in_cup-spin": _cup_spin,
    "cartpole-balance": _cartpole(1),
    "cartpole-swingup": _cartpole(1),
    "cartpole_two-poles": _cartpole(2),
    "cheetah-run": _cheetah_run,
    **{f"cheetah-{t}": _custom(f, _cheetah_state) for t, f in cheetah.REWARDS.items()},
    "hopper-hop": _hopper(hopping=True),
    "hopper-stand": _hopper(hopping=False),
    "hopper-hop_backwards": _hop_backwards,
    "pendulum-swingup": _pendulum_swingup,
    "pendulum-spin": _pendulum_spin,
    "point_mass-easy": _point_mass,
    "reacher-hard": _reacher,
    "reacher_three-hard": _reacher,
    "reacher_four-easy": _reacher,
    "reacher_four-hard": _reacher,
    "walker-stand": _planar_walker(0.0),
    "walker-walk": _planar_walker(1.0),
    "walker-run": _planar_walker(8.0),
    **{f"walker-{t}": _custom(f, _walker_state) for t, f in walker.REWARDS.items()},
    "wolf-walk": _planar_walker(1.0),
    "wolf-run": _planar_walker(8.0),
}
"""Task name -> vectorized true reward."""
