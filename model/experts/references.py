"""What a competent expert reaches on each task, to judge ours by.

Published state-based results (out of 1,000) for the dm_control tasks; a range is kept as its midpoint.
This project's custom tasks (and robots) have no published scale: they have no reference, and their own
expert return is what they report.
"""

REFERENCE_RETURNS: dict[str, float] = {
    "acrobot-swingup": 450.0,  # 300-600
    "ball_in_cup-catch": 980.0,
    "cartpole-balance": 1000.0,
    "cartpole-swingup": 850.0,
    "cheetah-run": 775.0,  # 700-850
    "hopper-hop": 325.0,  # 250-400
    "hopper-stand": 900.0,
    "pendulum-swingup": 830.0,
    "point_mass-easy": 900.0,
    "reacher-hard": 900.0,
    "walker-run": 750.0,
    "walker-stand": 980.0,
    "walker-walk": 960.0,
}

QUALITY_FRACTION = 0.6
"""An expert below this fraction of its reference is flagged as weak."""
BARS: dict[str, float] = {"hopper-hop": 200.0}
"""Explicit bars where the fraction of a wide range is not the right test."""


def quality_bar(task: str) -> float | None:
    """The return an expert of `task` must reach to count as competent; None without a reference."""
    if task in BARS:
        return BARS[task]
    reference = REFERENCE_RETURNS.get(task)
    return None if reference is None else QUALITY_FRACTION * reference
