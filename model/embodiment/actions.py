"""Actuator controls <-> per-token actions in [-1, 1].

One rule for every transmission: the token action is the generalized force the controls put on the token's
joint, along its canonical axis, divided by the largest force the actuators can put there. Decoding solves
the (usually square, diagonal) linear map back to controls in the least-squares sense and clips to ctrlrange;
for dm_control's tendon-driven point_mass this recovers the two tendon controls exactly.
"""

import numpy as np

from metacontroller.model.embodiment.spec import EmbodimentSpec
from metacontroller.model.errors import InvalidInputError


class ActionCodec:
    def __init__(self, spec: EmbodimentSpec) -> None:
        self.spec = spec
        moment = np.array([a.moment for a in spec.actuators]).reshape(spec.nu, spec.num_tokens)
        sign = np.array([t.sign for t in spec.tokens])
        limits = np.abs(spec.ctrlrange).max(axis=1)  # (nu,)
        scale = (np.abs(moment) * limits[:, None]).sum(axis=0)  # (J,)
        self._forward = np.divide(
            moment * sign, scale, out=np.zeros_like(moment), where=scale > 0
        )  # (nu, J): ctrl -> token action
        self._inverse = np.linalg.pinv(self._forward)  # (J, nu)
        self._low, self._high = spec.ctrlrange[:, 0], spec.ctrlrange[:, 1]

    def encode(self, ctrl: np.ndarray) -> np.ndarray:
        """ctrl [..., nu] -> token actions [..., J] (0 on unactuated tokens)."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if ctrl.shape[-1] != self.spec.nu:
            raise InvalidInputError(f"action must have {self.spec.nu} entries, got {ctrl.shape[-1]}")
        return np.clip(ctrl @ self._forward, -1.0, 1.0)

    def decode(self, tokens: np.ndarray) -> np.ndarray:
        """token actions [..., J] -> ctrl [..., nu], clipped to each actuator's ctrlrange."""
        tokens = np.asarray(tokens, dtype=np.float64)
        if tokens.shape[-1] != self.spec.num_tokens:
            raise InvalidInputError(f"token actions must have {self.spec.num_tokens} entries")
        return np.clip(tokens @ self._inverse, self._low, self._high)
