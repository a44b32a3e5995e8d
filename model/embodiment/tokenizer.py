"""State -> joint-level tokens, by forward kinematics on the embodiment's own model.

hinge token: [sin(theta), cos(theta), omega] where theta is the world-frame angle of the joint's child link
about the canonical joint axis (measured from the reference pose qpos0) and omega that link's world angular
velocity about the same axis, so the pair is consistent and independent of how the MJCF signs its axes.
slide token: [position, velocity, 0] along the canonical axis; position is 0 for a translation-invariant root.
global token: the task's extras vector, zero-padded to TOKEN_FEATURES.
"""

import mujoco
import numpy as np

from metacontroller.model.embodiment.spec import TOKEN_FEATURES, EmbodimentSpec
from metacontroller.model.errors import InvalidInputError


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


class StateTokenizer:
    """Turns (qpos, qvel, extras) of one embodiment into a (T, J, 3) feature array. Not thread-safe: it owns
    one MjData; make one per thread."""

    def __init__(self, spec: EmbodimentSpec) -> None:
        self.spec = spec
        self.model = spec.build_model()
        self.data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, self.data)
        joints = [t for t in spec.tokens if t.kind != "global"]
        self._hinge = np.array([i for i, t in enumerate(spec.tokens) if t.kind == "hinge"], dtype=np.int64)
        self._slide = np.array([i for i, t in enumerate(spec.tokens) if t.kind == "slide"], dtype=np.int64)
        self._global = spec.tokens[-1].kind == "global"
        body_id = {self.model.body(b).name: b for b in range(self.model.nbody)}
        self._hinge_body = np.array([body_id[spec.tokens[i].body] for i in self._hinge], dtype=np.int64)
        self._hinge_axis = np.array([spec.tokens[i].axis for i in self._hinge]).reshape(-1, 3)
        self._hinge_quat0 = np.array(self.data.xquat[self._hinge_body]).reshape(-1, 4)
        slides = [spec.tokens[i] for i in self._slide]
        self._slide_qpos = np.array([t.qpos_adr for t in slides], dtype=np.int64)
        self._slide_qvel = np.array([t.qvel_adr for t in slides], dtype=np.int64)
        self._slide_sign = np.array([t.sign for t in slides])
        self._slide_keep = np.array([0.0 if t.translation_invariant else 1.0 for t in slides])
        self._slide_qpos0 = np.array(self.model.qpos0[self._slide_qpos])
        self._num_joints = len(joints)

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

        quats = np.empty((steps, len(self._hinge), 4))
        omegas = np.empty((steps, len(self._hinge), 3))
        for t in range(steps):
            self.data.qpos[:] = qpos[t]
            self.data.qvel[:] = qvel[t]
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_comVel(self.model, self.data)
            quats[t] = self.data.xquat[self._hinge_body]
            omegas[t] = self.data.cvel[self._hinge_body, :3]
        # Twist of the link's rotation (relative to qpos0) about the joint axis: exact for planar chains.
        rel = _quat_mul(quats, _quat_conj(self._hinge_quat0))
        theta = 2.0 * np.arctan2(np.einsum("tjk,jk->tj", rel[..., 1:], self._hinge_axis), rel[..., 0])
        out[:, self._hinge, 0] = np.sin(theta)
        out[:, self._hinge, 1] = np.cos(theta)
        out[:, self._hinge, 2] = np.einsum("tjk,jk->tj", omegas, self._hinge_axis)

        position = (qpos[:, self._slide_qpos] - self._slide_qpos0) * self._slide_sign * self._slide_keep
        out[:, self._slide, 0] = position
        out[:, self._slide, 1] = qvel[:, self._slide_qvel] * self._slide_sign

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
