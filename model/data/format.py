"""One trajectory on disk: a compressed `.npz` of fixed arrays plus a JSON metadata string (no pickle).

The same format carries meta-training data, few-shot demonstrations and service uploads; see FORMAT.md.
Positions and rewards are float32 (a walker's root x reaches tens of metres), velocities, extras and
actions float16 (relative precision 1e-3 is far below the experts' own noise), the initial physics state
float64 so an episode can be restarted exactly.
"""

import io
import json
import os
import tempfile
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from metacontroller.model.errors import InvalidDataError

FORMAT_VERSION = 1
DTYPES = {
    "qpos": np.float32,
    "qvel": np.float16,
    "extras": np.float16,
    "action": np.float16,
    "reward": np.float32,
    "init_state": np.float64,
}
"""Array name -> on-disk dtype. Every array but init_state has T rows."""


@dataclass(frozen=True)
class TrajectoryMeta:
    task: str
    """Suite task name (or a user's task label for uploads)."""
    embodiment: str
    """Embodiment name; `embodiment_id` pins the exact MJCF."""
    embodiment_id: str = ""
    expert: str = "user"
    """What produced the actions: an expert kind (`mppi`, `cem`) or `user`."""
    stage: int = 0
    """Expert quality stage: adjacent stages are experts of similar quality (higher = stronger)."""
    seed: int = -1
    """Initial-state seed of `TaskEnv.reset` (-1: unknown)."""
    index: int = 0
    """Trajectory id within its task."""
    steps: int = 0
    """Control steps T (so summaries need not decompress arrays)."""
    episode_return: float = float("nan")
    """Sum of the true task reward."""
    cpu_seconds: float = 0.0
    wall_seconds: float = 0.0
    planner: dict = field(default_factory=dict)
    """The expert's settings, for the record."""
    format_version: int = FORMAT_VERSION


@dataclass(frozen=True)
class Trajectory:
    qpos: np.ndarray  # (T, nq)
    qvel: np.ndarray  # (T, nv)
    extras: np.ndarray  # (T, k)
    action: np.ndarray  # (T, nu), applied at the state of the same row
    reward: np.ndarray  # (T,), reward earned by that action (for scoring only)
    init_state: np.ndarray  # (nstate,) dm_control physics state before row 0's action
    meta: TrajectoryMeta

    def __len__(self) -> int:
        return len(self.action)


def save(trajectory: Trajectory, path: Path) -> None:
    """Write atomically (temp file in the same folder + rename): readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(to_bytes(trajectory))
        os.chmod(tmp, 0o644)  # mkstemp creates owner-only files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _open(path: Path):
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise InvalidDataError(f"{path}: not a readable .npz trajectory ({e})") from None


def _meta(path: Path, npz) -> TrajectoryMeta:
    try:
        raw = json.loads(str(npz["meta"]))
        return TrajectoryMeta(**raw)
    except KeyError:
        raise InvalidDataError(f"{path}: missing array 'meta'") from None
    except (ValueError, TypeError) as e:
        raise InvalidDataError(f"{path}: bad metadata ({e})") from None


def read_meta(path: Path) -> TrajectoryMeta:
    """Only the metadata (cheap: the arrays stay compressed on disk)."""
    with _open(path) as npz:
        return _meta(path, npz)


def load(path: Path) -> Trajectory:
    """Read one trajectory, checking it is internally consistent (not yet against an embodiment)."""
    with _open(path) as npz:
        meta = _meta(path, npz)
        arrays = {}
        for name in DTYPES:
            if name not in npz.files:
                raise InvalidDataError(f"{path}: missing array {name!r}")
            try:
                arrays[name] = npz[name]
            except (ValueError, OSError, zipfile.BadZipFile) as e:
                raise InvalidDataError(f"{path}: array {name!r} is corrupt ({e})") from None
    if meta.format_version != FORMAT_VERSION:
        raise InvalidDataError(f"{path}: format_version {meta.format_version}, expected {FORMAT_VERSION}")
    if meta.steps != len(arrays["action"]):
        rows = len(arrays["action"])
        raise InvalidDataError(f"{path}: metadata says {meta.steps} steps, array 'action' has {rows}")
    return Trajectory(**arrays, meta=meta)


def to_bytes(trajectory: Trajectory) -> bytes:
    """The file's bytes (what a client uploads)."""
    buffer = io.BytesIO()
    arrays = {name: np.asarray(getattr(trajectory, name), dtype=dtype) for name, dtype in DTYPES.items()}
    arrays["meta"] = np.array(json.dumps(asdict(trajectory.meta)))
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle
    return buffer.getvalue()
