"""State -> joint-level tokens, by forward kinematics on the embodiment's own joint tree (NumPy alone).

hinge token: [sin(theta), cos(theta), omega] where theta is the world-frame angle of the joint's child link
about the canonical joint axis (measured from the reference pose qpos0) and omega that link's world angular
velocity about the same axis, so the pair is consistent and independent of how the MJCF signs its axes.
slide token: [position, velocity, 0] along the canonical axis; position is 0 for a translation-invariant root.
global token: the task's extras vector, zero-padded to TOKEN_FEATURES.
"""

import numpy as np

from metacontroller.model.embodiment.kinematics import quat_conj, quat_mul
from metacontroller.model.embodiment.spec import TOKEN_FEATURES, EmbodimentSpec
from metacontroller.model.errors import InvalidInputError


class StateTokenizer:
    """Turns (qpos, qvel, extras) of one embodiment into a (T, J, 3) feature array."""

    def __init__(self, spec: EmbodimentSpec) -> None:
        self.spec = spec
        joints = [t for t in spec.tokens if t.kind != "global"]
        self._qpos = np.array([t.qpos_adr for t in joints], dtype=np.int64)
        self._qvel = np.array([t.qvel_adr for t in joints], dtype=np.int64)
        self._reference = np.array(spec.kinematics.reference).reshape(-1)
        self._hinge = np.array([i for i, t in enumerate(joints) if t.kind == "hinge"], dtype=np.int64)
        self._slide = np.array([i for i, t in enumerate(joints) if t.kind == "slide"], dtype=np.int64)
        self._global = spec.tokens[-1].kind == "global"
        # A link's frame is the one after the last joint of its body.
        last = {t.body: i for i, t in enumerate(joints)}
        self._hinge_link = np.array([last[joints[i].body] for i in self._hinge], dtype=np.int64)
        self._hinge_axis = np.array([joints[i].axis for i in self._hinge]).reshape(-1, 3)
        zeros = np.zeros((1, len(joints)))
        self._hinge_quat0 = spec.kinematics.forward(zeros, zeros)[0][0, self._hinge_link]
        slides = [joints[i] for i in self._slide]
        self._slide_sign = np.array([t.sign for t in slides])
        self._slide_keep = np.array([0.0 if t.translation_invariant else 1.0 for t in slides])

    def _check(self, name: str, array: np.ndarray, width: int) -> np.ndarray:
        array = np.asarray(array, dtype=np.float64)
        if array.ndim == 1:
            array = array[None]
        if array.ndim != 2 or array.shape[1] != width:
            raise InvalidInputError(f"{name} must have shape [T, {width}], got {list(array.shape)}")
        if not np.all(np.isfinite(array)):
            step = int(np.argwhere(~np.isfinite(array))[0, 0])
            raise InvalidInputError(f"{name} has a non-finite value at step {step}")
        return array

    def __call__(self, qpos: np.ndarray, qvel: np.ndarray, extras: np.ndarray | None = None) -> np.ndarray:
        """qpos [T, nq], qvel [T, nv], extras [T, k] (or 1-D for a single step) -> features [T, J, 3]."""
        spec = self.spec
        qpos = self._check("qpos", qpos, spec.nq)
        qvel = self._check("qvel", qvel, spec.nv)
        steps = qpos.shape[0]
        if qvel.shape[0] != steps:
            raise InvalidInputError(f"qpos has {steps} steps but qvel has {qvel.shape[0]}")
        out = np.zeros((steps, spec.num_tokens, TOKEN_FEATURES))

        moved = qpos[:, self._qpos] - self._reference
        quats, omegas = spec.kinematics.forward(moved, qvel[:, self._qvel])
        quats, omegas = quats[:, self._hinge_link], omegas[:, self._hinge_link]
        # Twist of the link's rotation (relative to qpos0) about the joint axis: exact for planar chains.
        rel = quat_mul(quats, quat_conj(self._hinge_quat0))
        theta = 2.0 * np.arctan2(np.einsum("tjk,jk->tj", rel[..., 1:], self._hinge_axis), rel[..., 0])
        out[:, self._hinge, 0] = np.sin(theta)
        out[:, self._hinge, 1] = np.cos(theta)
        out[:, self._hinge, 2] = np.einsum("tjk,jk->tj", omegas, self._hinge_axis)

        out[:, self._slide, 0] = moved[:, self._slide] * self._slide_sign * self._slide_keep
        out[:, self._slide, 1] = qvel[:, self._qvel[self._slide]] * self._slide_sign

        if self._global:
            if extras is None:
                raise InvalidInputError(f"extras of size {spec.extras_dim} are required for this embodiment")
            extras = self._check("extras", extras, spec.extras_dim)
            if extras.shape[0] != steps:
                raise InvalidInputError(f"qpos has {steps} steps but extras has {extras.shape[0]}")
            out[:, -1, : spec.extras_dim] = extras
        elif extras is not None and np.size(extras) > 0:
            raise InvalidInputError("this embodiment takes no extras")
        return out
