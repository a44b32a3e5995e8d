"""A planning copy of a task's MjModel whose sensors read out every quantity its reward needs.

`mujoco.rollout` returns `sensordata` for each rolled-out step, so adding framepos / framezaxis /
subtreelinvel / joint sensors lets the planner score thousands of states without Python-side kinematics.
The sensors are appended after the robot's own, so the copy has the same state layout as the task's model.
"""

import warnings
from dataclasses import dataclass

import mujoco
import numpy as np

from metacontroller.model.suite import TaskEnv

S = mujoco.mjtSensor
Obj = mujoco.mjtObj


@dataclass(frozen=True)
class Probe:
    name: str
    sensor: mujoco.mjtSensor
    objtype: mujoco.mjtObj
    objname: str


_PREFIX = {Obj.mjOBJ_XBODY: "pos", Obj.mjOBJ_BODY: "com", Obj.mjOBJ_SITE: "site", Obj.mjOBJ_GEOM: "geom"}


def _pos(obj: str, objtype: mujoco.mjtObj = Obj.mjOBJ_XBODY) -> Probe:
    """World position: XBODY = body frame (`xpos`), BODY = inertial frame (`xipos`), or a site / geom."""
    prefix = _PREFIX[objtype]
    return Probe(f"{prefix}:{obj}", S.mjSENS_FRAMEPOS, objtype, obj)


def _zaxis(body: str) -> Probe:
    """The body's z axis in world coordinates: its `xmat[:, 2]`, so `[..., 2]` is dm_control's `zz`."""
    return Probe(f"zaxis:{body}", S.mjSENS_FRAMEZAXIS, Obj.mjOBJ_XBODY, body)


def _linvel(body: str) -> Probe:
    return Probe(f"linvel:{body}", S.mjSENS_SUBTREELINVEL, Obj.mjOBJ_BODY, body)


def _qpos(joint: str) -> Probe:
    return Probe(f"qpos:{joint}", S.mjSENS_JOINTPOS, Obj.mjOBJ_JOINT, joint)


def _qvel(joint: str) -> Probe:
    return Probe(f"qvel:{joint}", S.mjSENS_JOINTVEL, Obj.mjOBJ_JOINT, joint)


_WALKER_BODIES = ("torso", "right_foot", "left_foot", "right_thigh", "left_thigh")
PROBES: dict[str, tuple[Probe, ...]] = {
    "acrobot": (_pos("tip", Obj.mjOBJ_SITE), _pos("target", Obj.mjOBJ_SITE)),
    "ball_in_cup": (_pos("target", Obj.mjOBJ_SITE), _pos("ball"), _qvel("ball_x"), _qvel("ball_z")),
    "cartpole": (_zaxis("pole_1"), _qpos("slider"), _qvel("hinge_1")),
    "cartpole_two": (_zaxis("pole_1"), _zaxis("pole_2"), _qpos("slider"), _qvel("hinge_1"), _qvel("hinge_2")),
    "cheetah": (
        _pos("torso"), _pos("bfoot"), _pos("ffoot"), _linvel("torso"), _qvel("rooty"), _zaxis("torso"),
    ),
    "hopper": (_pos("torso", Obj.mjOBJ_BODY), _pos("foot", Obj.mjOBJ_BODY), _linvel("torso"), _pos("torso")),
    "pendulum": (_zaxis("pole"), _qvel("hinge")),
    "point_mass": (_pos("target", Obj.mjOBJ_GEOM), _pos("pointmass", Obj.mjOBJ_GEOM)),
    "reacher": (_pos("target", Obj.mjOBJ_GEOM), _pos("finger", Obj.mjOBJ_GEOM)),
    "reacher_three": (_pos("target", Obj.mjOBJ_GEOM), _pos("finger", Obj.mjOBJ_GEOM)),
    "reacher_four": (_pos("target", Obj.mjOBJ_GEOM), _pos("finger", Obj.mjOBJ_GEOM)),
    "walker": (*(_pos(b) for b in _WALKER_BODIES), _zaxis("torso"), _linvel("torso"), _qvel("rooty")),
    "wolf": (_pos("torso"), _zaxis("torso"), _linvel("torso")),
}
"""Embodiment -> the probes its tasks' rewards (and planning shaping terms) read."""

_SYNCED = ("body_pos", "body_quat", "geom_pos", "geom_size", "site_pos", "site_size", "body_mass")
"""Model fields a task may randomize per episode (e.g. the reacher's target position)."""


class PlanningModel:
    """`model` is the task's MjModel plus probes; `readings(sensordata)` names the probe values."""

    def __init__(self, env: TaskEnv) -> None:
        # The robot's own MJCF (not the canonical re-export) so compile-time steps such as dm_control
        # cheetah's settotalmass give bit-identical masses.
        xml, assets = env.embodiment.model()
        xml = xml.decode() if isinstance(xml, bytes) else xml
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*settotalmass.*")
            spec = mujoco.MjSpec.from_string(xml, include=dict(assets))
            for p in PROBES[env.info.embodiment]:
                spec.add_sensor(name=f"probe/{p.name}", type=p.sensor, objtype=p.objtype, objname=p.objname)
            self.model: mujoco.MjModel = spec.compile()
        task_model = env.physics.model.ptr
        for size in ("nq", "nv", "nu", "na", "nbody", "ngeom", "nsite"):
            if getattr(self.model, size) != getattr(task_model, size):
                raise RuntimeError(f"planning model of {env.name} differs from the task's in {size}")
        # The task's physics options (integrator, timestep) are what the expert must plan with.
        self.model.opt.timestep = task_model.opt.timestep
        self.model.opt.integrator = task_model.opt.integrator
        self._slices = {}
        for p in PROBES[env.info.embodiment]:
            sensor = self.model.sensor(f"probe/{p.name}")
            self._slices[p.name] = slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))
        self.sync(env)

    def sync(self, env: TaskEnv) -> None:
        """Copy the per-episode model randomization of the task (call after every reset)."""
        task_model = env.physics.model.ptr
        for field in _SYNCED:
            getattr(self.model, field)[:] = getattr(task_model, field)

    def readings(self, sensordata: np.ndarray) -> dict[str, np.ndarray]:
        """sensordata [..., nsensordata] -> probe name -> [..., dim] (a trailing dim of 1 is dropped)."""
        out = {}
        for name, s in self._slices.items():
            value = sensordata[..., s]
            out[name] = value[..., 0] if value.shape[-1] == 1 else value
        return out

    def constant(self, kind: str, name: str) -> np.ndarray:
        """A model constant a reward needs, e.g. constant('geom_size', 'target')."""
        obj = {"geom_size": self.model.geom, "site_size": self.model.site}[kind](name)
        return np.array(obj.size)
