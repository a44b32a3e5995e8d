import mujoco
import numpy as np
import pytest
from support.robots import spatial_arm

from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.suite import EMBODIMENTS, embodiment_spec


def mujoco_frames(spec: EmbodimentSpec, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's xquat and world angular velocity (cvel[:3]) of every joint's body, step by step."""
    model = spec.build_model()
    data = mujoco.MjData(model)
    bodies = model.jnt_bodyid
    quats, omegas = [], []
    for q, v in zip(qpos, qvel, strict=True):
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_comVel(model, data)
        quats.append(data.xquat[bodies].copy())
        omegas.append(data.cvel[bodies, :3].copy())
    return np.array(quats), np.array(omegas)


@pytest.mark.parametrize("name", [*sorted(EMBODIMENTS), "spatial_arm"])
def test_link_frames_equal_mujocos(name):
    spec = EmbodimentSpec.from_mjcf(spatial_arm()) if name == "spatial_arm" else embodiment_spec(name)
    rng = np.random.default_rng(0)
    qpos, qvel = rng.normal(size=(20, spec.nq)) * 2.0, rng.normal(size=(20, spec.nv)) * 3.0
    joints = [t for t in spec.tokens if t.kind != "global"]
    angle = qpos[:, [t.qpos_adr for t in joints]] - np.array(spec.kinematics.reference)
    quat, omega = spec.kinematics.forward(angle, qvel[:, [t.qvel_adr for t in joints]])
    # A body's frame is the one after its last joint.
    last = [max(i for i, u in enumerate(joints) if u.body == t.body) for t in joints]
    expected_quat, expected_omega = mujoco_frames(spec, qpos, qvel)
    np.testing.assert_allclose(quat[:, last], expected_quat, atol=1e-12)
    np.testing.assert_allclose(omega[:, last], expected_omega, atol=1e-12)


def test_a_spec_stored_before_it_carried_kinematics_reads_back_the_same():
    spec = EmbodimentSpec.from_mjcf(spatial_arm())
    stored = spec.to_dict()
    del stored["kinematics"]
    assert EmbodimentSpec.from_dict(stored) == spec == EmbodimentSpec.from_json(spec.to_json())
