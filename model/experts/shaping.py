"""Planning-only shaping terms: they guide the sampler where the true reward is flat; reported returns never
include them. Same signature as the vectorized rewards."""

import numpy as np

from metacontroller.model.experts.probes import PlanningModel
from metacontroller.model.experts.rewards import Readings, RewardFn


def _distance(a: str, b: str, scale: float, dims: slice = slice(None)) -> RewardFn:
    """-scale * distance between two probed points: a slope toward sparse targets."""

    def shaping(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
        return -scale * np.linalg.norm(r[a][..., dims] - r[b][..., dims], axis=-1)

    return shaping


def _torso_height(scale: float) -> RewardFn:
    """Rewards getting the torso up at all: the true standing term is flat for a walker lying down."""
    return lambda r, ctrl, pm: scale * np.clip(r["pos:torso"][..., 2], 0.0, 1.3)


def _hopper(direction: float) -> RewardFn:
    """Hopper: the true standing term is an indicator of torso-over-foot height >= 0.6 m, and the hop
    rewards are zero until the hopper already moves; slope toward both (direction 0: stand still)."""

    def shaping(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
        height = np.clip(r["com:torso"][..., 2] - r["com:foot"][..., 2], 0.0, 0.7)
        return 0.5 * height + 0.2 * np.clip(direction * r["linvel:torso"][..., 0], -1.0, 2.0)

    return shaping


def _cart_drift(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    """Keeps the cart near the middle of its track beyond the horizon."""
    return -0.1 * r["qpos:slider"] ** 2


def _pole_up(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    """Pendulum swing-up: the true reward is zero outside 8 degrees of vertical."""
    return 0.2 * (1 + r["zaxis:pole"][..., 2]) / 2


def _roll_over(r: Readings, ctrl: np.ndarray, pm: PlanningModel) -> np.ndarray:
    """Cheetah legs_up: the true upside-down term is zero until the torso is past vertical, so no rollout from
    a standing cheetah sees any reward; slope toward turning over."""
    # Leaning alone ends propped on a leg (pitch ~0.35 rad); rotation speed until it is over gets it round.
    upright = r["zaxis:torso"][..., 2]
    spin = np.minimum(np.abs(r["qvel:rooty"]), 8.0) / 8.0
    return 0.3 * (1 - upright) / 2 + 0.1 * spin * (upright > 0)


SHAPING: dict[str, RewardFn] = {
    "ball_in_cup-catch": _distance("site:target", "pos:ball", 1.0),
    "cartpole-balance": _cart_drift,
    "cartpole-swingup": _cart_drift,
    "cartpole_two-poles": _cart_drift,
    "cheetah-legs_up": _roll_over,
    "hopper-hop": _hopper(1.0),
    "hopper-hop_backwards": _hopper(-1.0),
    "hopper-stand": _hopper(0.0),
    "pendulum-swingup": _pole_up,
    "point_mass-easy": _distance("geom:target", "geom:pointmass", 1.0),
    "reacher-hard": _distance("geom:target", "geom:finger", 2.0, slice(0, 2)),
    "reacher_three-hard": _distance("geom:target", "geom:finger", 2.0, slice(0, 2)),
    "reacher_four-easy": _distance("geom:target", "geom:finger", 2.0, slice(0, 2)),
    "reacher_four-hard": _distance("geom:target", "geom:finger", 2.0, slice(0, 2)),
    **{f"walker-{t}": _torso_height(0.3) for t in ("stand", "walk", "run", "walk_backwards", "arabesque")},
    **{f"wolf-{t}": _torso_height(0.3) for t in ("walk", "run")},
}
"""Task -> extra planning reward per state."""
