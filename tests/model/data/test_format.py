"""The trajectory file format: round trip, atomic layout, and clear errors for bad files."""

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest

from metacontroller.model.data.format import Trajectory, TrajectoryMeta, load, read_meta, save
from metacontroller.model.data.store import TaskDataset, trajectory_path
from metacontroller.model.data.validate import validate
from metacontroller.model.errors import InvalidDataError
from metacontroller.model.suite import embodiment_spec

TASK = "reacher_four-easy"
STEPS = 12


def _trajectory(index: int = 0, **arrays) -> Trajectory:
    spec = embodiment_spec("reacher_four")
    rng = np.random.default_rng(index)
    fields = {
        "qpos": rng.normal(size=(STEPS, spec.nq)),
        "qvel": rng.normal(size=(STEPS, spec.nv)),
        "extras": rng.normal(size=(STEPS, spec.extras_dim)),
        "action": rng.uniform(-1, 1, size=(STEPS, spec.nu)),
        "reward": rng.uniform(size=STEPS),
        "init_state": rng.normal(size=2 * spec.nq + 1),
    }
    fields.update(arrays)
    meta = TrajectoryMeta(task=TASK, embodiment="reacher_four", embodiment_id=spec.id, expert="mppi",
                          seed=index, index=index, steps=STEPS, episode_return=float(fields["reward"].sum()))
    return Trajectory(**fields, meta=meta)


def test_round_trip_keeps_values_to_storage_precision(tmp_path: Path) -> None:
    original = _trajectory()
    path = trajectory_path(tmp_path, TASK, 0)
    save(original, path)
    loaded = load(path)
    assert loaded.meta == original.meta
    np.testing.assert_allclose(loaded.qpos, original.qpos, rtol=1e-6)
    np.testing.assert_array_equal(loaded.init_state, original.init_state)  # float64: exact
    np.testing.assert_allclose(loaded.action, original.action, atol=1e-3)
    assert loaded.qvel.dtype == np.float16 and loaded.qpos.dtype == np.float32
    assert read_meta(path) == original.meta
    assert [p.name for p in path.parent.iterdir()] == ["00000.npz"]  # no temp files left behind
    validate(loaded, embodiment_spec("reacher_four"), TASK)


def test_dataset_is_lazy_and_sorted_by_id(tmp_path: Path) -> None:
    for index in (3, 1):
        save(_trajectory(index), trajectory_path(tmp_path, TASK, index))
    dataset = TaskDataset(TASK, tmp_path)
    assert dataset.indices == [1, 3] and len(dataset) == 2
    assert [t.meta.index for t in dataset] == [1, 3]
    with pytest.raises(KeyError):
        dataset[2]


def test_corrupted_file_is_rejected_with_its_path(tmp_path: Path) -> None:
    path = trajectory_path(tmp_path, TASK, 0)
    save(_trajectory(), path)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(InvalidDataError, match="00000.npz"):
        load(path)


def test_missing_array_is_named(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    save(_trajectory(), path)
    with zipfile.ZipFile(path) as z:
        kept = {n: z.read(n) for n in z.namelist() if n != "qvel.npy"}
    with zipfile.ZipFile(path, "w") as z:
        for name, data in kept.items():
            z.writestr(name, data)
    with pytest.raises(InvalidDataError, match="missing array 'qvel'"):
        load(path)


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"qpos": np.zeros((STEPS, 3))}, r"qpos has shape \(12, 3\), expected \(12, 4\)"),
        ({"reward": np.zeros(STEPS + 1)}, "reward has shape"),
        ({"qvel": np.where(np.arange(STEPS)[:, None] == 5, np.nan, 0.0) + np.zeros((STEPS, 4))},
         "qvel is not finite at step 5"),
        ({"action": np.full((STEPS, 4), 1.5)}, r"action\[0, 0\] = 1.5 is outside the ctrlrange"),
    ],
)
def test_bad_arrays_name_array_and_step(tmp_path: Path, arrays: dict, message: str) -> None:
    path = tmp_path / "bad.npz"
    save(_trajectory(**arrays), path)
    with pytest.raises(InvalidDataError, match=message):
        validate(load(path), embodiment_spec("reacher_four"), TASK, source=str(path))


def test_wrong_task_or_embodiment_is_rejected() -> None:
    trajectory = _trajectory()
    with pytest.raises(InvalidDataError, match="expected 'reacher_four-hard'"):
        validate(trajectory, embodiment_spec("reacher_four"), "reacher_four-hard")
    with pytest.raises(InvalidDataError, match="not 'reacher_three'"):
        validate(trajectory, embodiment_spec("reacher_three"))


def test_metadata_must_match_arrays(tmp_path: Path) -> None:
    trajectory = _trajectory()
    path = tmp_path / "steps.npz"
    save(dataclasses.replace(trajectory, meta=dataclasses.replace(trajectory.meta, steps=3)), path)
    with pytest.raises(InvalidDataError, match="metadata says 3 steps"):
        load(path)
    save(dataclasses.replace(trajectory, meta=dataclasses.replace(trajectory.meta, index=7)),
         trajectory_path(tmp_path, TASK, 0))
    with pytest.raises(InvalidDataError, match="does not match the file name"):
        TaskDataset(TASK, tmp_path)[0]
