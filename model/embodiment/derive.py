"""Compiled MJCF -> EmbodimentSpec: tokens, actuators and kinematics, read from the `MjModel` alone.

Every slide and hinge joint becomes one token, in the model's kinematic-tree order; an embodiment whose tasks
carry extra observations (touch sensors, a vector to a target) gets one trailing global token. Nothing here
knows any robot by name: axes, root translation invariance and the actuator-to-joint map are read from the
compiled model.
"""

import dataclasses
from collections.abc import Mapping

import mujoco
import numpy as np

from metacontroller.model.embodiment.kinematics import IDENTITY, Kinematics, Quaternion, quat_mul
from metacontroller.model.embodiment.mjcf import compile_mjcf, content_id
from metacontroller.model.embodiment.spec import MAX_TOKENS, TOKEN_FEATURES, Actuator, EmbodimentSpec, Token
from metacontroller.model.errors import InvalidInputError, UnsupportedEmbodimentError


def spec_from_mjcf(
    xml: str | bytes, name: str = "", extras_dim: int = 0, assets: Mapping[str, bytes] | None = None
) -> EmbodimentSpec:
    """Compile `xml` and derive its token layout. Raises InvalidMJCFError / UnsupportedEmbodimentError."""
    if not 0 <= extras_dim <= TOKEN_FEATURES:
        raise InvalidInputError(f"extras_dim must be in [0, {TOKEN_FEATURES}], got {extras_dim}")
    canonical, model = compile_mjcf(xml, assets)
    tokens = _joint_tokens(model)
    moments = _actuator_moments(model)  # (nu, nv)
    dof_of_token = [t.qvel_adr for t in tokens]
    actuated_dofs = np.abs(moments).sum(axis=0) > 0
    tokens = [dataclasses.replace(t, actuated=bool(actuated_dofs[t.qvel_adr])) for t in tokens]
    if not any(t.actuated for t in tokens):
        raise UnsupportedEmbodimentError("the model has no actuated slide or hinge joint")
    if extras_dim:
        tokens.append(Token(kind="global", name="extras"))
    if len(tokens) > MAX_TOKENS:
        raise UnsupportedEmbodimentError(f"the model has {len(tokens)} tokens; at most {MAX_TOKENS}")
    actuators = []
    for i in range(model.nu):
        per_token = [float(moments[i, d]) for d in dof_of_token] + [0.0] * (1 if extras_dim else 0)
        actuators.append(
            Actuator(
                name=model.actuator(i).name or f"actuator{i}",
                ctrlrange=(float(model.actuator_ctrlrange[i, 0]), float(model.actuator_ctrlrange[i, 1])),
                moment=tuple(per_token),
            )
        )
    return EmbodimentSpec(
        id=content_id(canonical, extras_dim),
        name=name or model.names[: model.names.find(b"\0")].decode() or "robot",
        mjcf=canonical,
        nq=model.nq,
        nv=model.nv,
        nu=model.nu,
        extras_dim=extras_dim,
        tokens=tuple(tokens),
        actuators=tuple(actuators),
        kinematics=kinematics_of(model),
    )


def kinematics_of(model: mujoco.MjModel) -> Kinematics:
    """The constants of `Kinematics` for a model whose joints are all slides and hinges."""
    last_joint: dict[int, int] = {}  # body -> its last joint so far (joints come in body order)
    parent, offset = [], []
    for j in range(model.njnt):
        body = int(model.jnt_bodyid[j])
        if body in last_joint:
            parent.append(last_joint[body])
            offset.append(IDENTITY)
        else:
            rotation = np.array(model.body_quat[body], dtype=np.float64)
            above = int(model.body_parentid[body])
            while above != 0 and above not in last_joint:  # bodies without joints: fixed rotations
                rotation = quat_mul(np.array(model.body_quat[above], dtype=np.float64), rotation)
                above = int(model.body_parentid[above])
            parent.append(last_joint.get(above, -1))
            offset.append(_quaternion(rotation))
        last_joint[body] = j
    return Kinematics(
        parent=tuple(parent),
        offset=tuple(offset),
        axis=tuple((float(a[0]), float(a[1]), float(a[2])) for a in model.jnt_axis),
        hinge=tuple(bool(t == mujoco.mjtJoint.mjJNT_HINGE) for t in model.jnt_type),
        reference=tuple(float(model.qpos0[model.jnt_qposadr[j]]) for j in range(model.njnt)),
    )


def _quaternion(q: np.ndarray) -> Quaternion:
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _canonical_axis(axis: np.ndarray) -> tuple[np.ndarray, float]:
    # Mirror-image conventions (walker's hinges are "0 -1 0", cheetah's "0 1 0") must give the same
    # features, so every axis is flipped to point along the positive side of its dominant component.
    sign = 1.0 if axis[int(np.argmax(np.abs(axis)))] >= 0 else -1.0
    return axis * sign, sign


def _joint_tokens(model: mujoco.MjModel) -> list[Token]:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # world axes at the reference pose qpos0
    gravity = model.opt.gravity / (np.linalg.norm(model.opt.gravity) or 1.0)
    tokens = []
    for j in range(model.njnt):
        joint = model.joint(j)
        kind = int(model.jnt_type[j])
        if kind in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            label = "free" if kind == mujoco.mjtJoint.mjJNT_FREE else "ball"
            raise UnsupportedEmbodimentError(
                f"joint {joint.name!r} is a {label} joint; only slide and hinge joints are supported"
            )
        axis, sign = _canonical_axis(np.array(data.xaxis[j], dtype=np.float64))
        body = int(model.jnt_bodyid[j])
        is_slide = kind == mujoco.mjtJoint.mjJNT_SLIDE
        tokens.append(
            Token(
                kind="slide" if is_slide else "hinge",
                name=joint.name or f"joint{j}",
                joint=j,
                qpos_adr=int(model.jnt_qposadr[j]),
                qvel_adr=int(model.jnt_dofadr[j]),
                axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                sign=sign,
                body=model.body(body).name,
                parent=model.body(int(model.body_parentid[body])).name,
                translation_invariant=is_slide and _moves_robot_freely(model, j, axis, gravity),
            )
        )
    return tokens


def _moves_robot_freely(model: mujoco.MjModel, joint: int, axis: np.ndarray, gravity: np.ndarray) -> bool:
    """A slide joint is a symmetry of the dynamics when it is unlimited, horizontal, and carries every
    other joint of the robot (a planar walker's root x). Then its absolute position carries no information."""
    if model.jnt_limited[joint] or abs(float(axis @ gravity)) > 1e-6:
        return False
    body = int(model.jnt_bodyid[joint])
    for other in range(model.njnt):
        b = int(model.jnt_bodyid[other])
        while b not in (body, 0):
            b = int(model.body_parentid[b])
        if b != body:
            return False
    return True


def _actuator_moments(model: mujoco.MjModel) -> np.ndarray:
    """Constant actuator moment matrix (nu, nv): generalized force per unit control.

    Joint transmissions contribute their gear; fixed tendons contribute gear x coefficient on every joint
    they couple (dm_control's point_mass). Transmissions whose moment changes with the state are refused.
    """
    moments = np.zeros((model.nu, model.nv))
    for i in range(model.nu):
        name = model.actuator(i).name or f"actuator{i}"
        trn = int(model.actuator_trntype[i])
        target = int(model.actuator_trnid[i, 0])
        gear = float(model.actuator_gear[i, 0])
        if not model.actuator_ctrllimited[i]:
            raise UnsupportedEmbodimentError(f"actuator {name!r} has no ctrlrange; give it one")
        if trn in (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT):
            moments[i, model.jnt_dofadr[target]] += gear
        elif trn == mujoco.mjtTrn.mjTRN_TENDON:
            start, count = int(model.tendon_adr[target]), int(model.tendon_num[target])
            for w in range(start, start + count):
                if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                    raise UnsupportedEmbodimentError(
                        f"actuator {name!r} drives spatial tendon {model.tendon(target).name!r}, whose "
                        "moment depends on the state; only fixed (joint) tendons are supported"
                    )
                moments[i, model.jnt_dofadr[model.wrap_objid[w]]] += gear * float(model.wrap_prm[w])
        else:
            label = mujoco.mjtTrn(trn).name.removeprefix("mjTRN_").lower()
            raise UnsupportedEmbodimentError(
                f"actuator {name!r} uses a {label} transmission, whose moment depends on the state; "
                "only joint and fixed-tendon transmissions are supported"
            )
    return moments
