"""Uploaded demonstrations -> validated `Trajectory` objects in the project's dataset format (model/data).

Accepts an NPZ of stacked arrays (`qpos [N,T,nq]`, `qvel [N,T,nv]`, `action [N,T,nu]`, optional
`extras [N,T,k]`) or a list of per-trajectory dicts (JSON, lengths may differ). Every message names the
trajectory, the array and, where it applies, the step.
"""

import io
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from metacontroller.model.data.format import DTYPES, Trajectory, TrajectoryMeta
from metacontroller.model.data.validate import validate
from metacontroller.model.embodiment import EmbodimentSpec
from metacontroller.model.errors import InvalidDataError
from metacontroller.service.errors import PayloadTooLargeError

REQUIRED = ("qpos", "qvel", "action")
OPTIONAL = ("extras",)
FLOAT16_MAX = float(np.finfo(np.float16).max)


@dataclass(frozen=True)
class DemoLimits:
    max_trajectories: int
    min_steps: int
    max_steps: int
    max_bytes: int
    """Largest uncompressed NPZ content (bounds memory: a zip bomb is refused before it is inflated)."""


def _widths(spec: EmbodimentSpec) -> dict[str, int]:
    return {"qpos": spec.nq, "qvel": spec.nv, "action": spec.nu, "extras": spec.extras_dim}


def _numeric(name: str, where: str, value: Any) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (ValueError, TypeError):
        raise InvalidDataError(f"{where}: {name} is not a rectangular array of numbers") from None
    return array


def parse_npz(data: bytes, spec: EmbodimentSpec, limits: DemoLimits) -> list[dict[str, np.ndarray]]:
    """Split stacked NPZ arrays into per-trajectory dicts."""
    try:
        members = zipfile.ZipFile(io.BytesIO(data)).infolist()
    except (zipfile.BadZipFile, ValueError, OSError) as e:
        raise InvalidDataError(f"the upload is not an NPZ file ({e})") from None
    inflated = sum(m.file_size for m in members)
    if inflated > limits.max_bytes:
        raise PayloadTooLargeError(
            f"the NPZ holds {inflated} bytes uncompressed; the limit is {limits.max_bytes}"
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            unknown = sorted(set(npz.files) - set(REQUIRED) - set(OPTIONAL))
            if unknown:
                raise InvalidDataError(f"unknown array(s) {unknown}; expected {list(REQUIRED + OPTIONAL)}")
            arrays = {name: npz[name] for name in npz.files}
    except InvalidDataError:
        raise
    except Exception as e:  # numpy raises many kinds on hostile files (pickled objects, bad headers)
        raise InvalidDataError(f"the NPZ file could not be read ({type(e).__name__}: {e})") from None
    widths = _widths(spec)
    count = None
    for name, array in arrays.items():
        if array.dtype.kind not in "fiu":
            raise InvalidDataError(f"{name} has dtype {array.dtype}; expected numbers")
        if array.ndim != 3 or array.shape[2] != widths[name]:
            raise InvalidDataError(
                f"{name} has shape {array.shape}; expected [N, T, {widths[name]}]"
            )
        if count is not None and array.shape[:2] != count:
            raise InvalidDataError(f"{name} has shape {array.shape}; the other arrays start with {count}")
        count = array.shape[:2]
    missing = [n for n in REQUIRED if n not in arrays]
    if missing:
        raise InvalidDataError(f"missing array(s) {missing}")
    return [{name: array[i] for name, array in arrays.items()} for i in range(len(arrays["qpos"]))]


def build_trajectories(
    raw: Sequence[Mapping[str, Any]], spec: EmbodimentSpec, task: str, limits: DemoLimits
) -> list[Trajectory]:
    """Per-trajectory arrays -> validated Trajectory objects (stored dtypes applied)."""
    if not raw:
        raise InvalidDataError("no trajectories were uploaded")
    if len(raw) > limits.max_trajectories:
        raise InvalidDataError(f"{len(raw)} trajectories uploaded; at most {limits.max_trajectories}")
    out = []
    for i, item in enumerate(raw):
        where = f"trajectory {i}"
        unknown = sorted(set(item) - set(REQUIRED) - set(OPTIONAL))
        if unknown:
            raise InvalidDataError(f"{where}: unknown field(s) {unknown}")
        for name in REQUIRED:
            if item.get(name) is None:
                raise InvalidDataError(f"{where}: {name} is missing")
        arrays = {name: _numeric(name, where, item[name]) for name in REQUIRED}
        steps = len(arrays["action"]) if arrays["action"].ndim else 0
        if item.get("extras") is not None:
            arrays["extras"] = _numeric("extras", where, item["extras"])
        elif spec.extras_dim:
            raise InvalidDataError(
                f"{where}: extras is missing; the embodiment has extras_dim={spec.extras_dim}"
            )
        else:
            arrays["extras"] = np.zeros((steps, 0))
        if not limits.min_steps <= steps <= limits.max_steps:
            raise InvalidDataError(
                f"{where}: {steps} steps; a trajectory needs {limits.min_steps} to {limits.max_steps} steps"
            )
        for name, array in arrays.items():
            # Stored as float16 (FORMAT.md): a finite value past its range would silently become inf.
            over: np.ndarray | list = (
                np.argwhere(np.isfinite(array) & (np.abs(array) > FLOAT16_MAX))
                if DTYPES[name] == np.float16
                else []
            )
            if len(over):
                index = tuple(int(j) for j in over[0])
                raise InvalidDataError(
                    f"{where}: {name}{list(index)} = {array[index]:.4g} exceeds ±{FLOAT16_MAX:g}"
                )
        trajectory = Trajectory(
            qpos=arrays["qpos"],
            qvel=arrays["qvel"],
            extras=arrays["extras"],
            action=arrays["action"],
            reward=np.zeros(steps, dtype=np.float32),  # demonstrations are reward-free
            init_state=np.zeros(0),
            meta=TrajectoryMeta(task=task, embodiment=spec.name, embodiment_id=spec.id, index=i, steps=steps),
        )
        validate(trajectory, spec, source=where)  # shapes, finite values, actions within ctrlrange
        out.append(trajectory)
    return out
